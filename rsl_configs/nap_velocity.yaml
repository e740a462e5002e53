# Velocity control (envs/tasks/velocity.py): a target velocity up to 3 m/s in any direction per episode,
# 200-frame episodes, the error measured after a 90-frame transition (paper).
base: nap_base.yaml
env:
  episode_length_s: 6.6666667  # 200 frames at 30 Hz
task:
  change_every_s: [2.0, 4.0]  # time-varying targets while training (paper); evaluation: eval_velocity.yaml
runner:
  experiment_name: nap_velocity
