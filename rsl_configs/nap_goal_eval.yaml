# The paper's far-goal evaluation: goals at 5 m, uniformly within +-45 deg of the initial heading.
base: nap_goal.yaml
task:
  goal_distance: [5.0, 5.0]
  goal_angle_deg: 45.0
