# The paper's evaluation of velocity control (play.py --overlay): one target per 200-frame episode, the velocity
# error taken after a 90-frame transition. Training (nap_velocity.yaml) changes targets every 2-4 s instead.
task:
  change_every_s: null
  transition_frames: 90
env:
  episode_length_s: 6.6666667  # 200 frames at 30 Hz
