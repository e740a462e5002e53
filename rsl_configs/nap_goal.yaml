# Far goal reaching (envs/tasks/goal.py): training goals anywhere within 6 m; the paper's evaluation distribution
# is the overlay eval_goal.yaml (play.py --overlay: 5 m, within +-45 deg of the initial heading).
base: nap_base.yaml
runner:
  experiment_name: nap_goal
task:
  goal_distance: [0.0, 6.0]
  goal_angle_deg: 180.0
