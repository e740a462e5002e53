# Overlay (play.py --overlay): the paper's far-goal evaluation, for NaP and every baseline alike: goals at 5 m,
# uniformly within +-45 deg of the initial heading.
task:
  goal_distance: [5.0, 5.0]
  goal_angle_deg: 45.0
env:
  scene:
    # room for every world lying down (rsl_configs/nap_base.yaml says why), also for checkpoints trained with less
    nconmax: 160
