# Overlay (play.py --overlay): hand-reaching evaluation: one target per episode, 2 s to reach it (the 0.2 s hold
# included); the success rate is the rate of targets reached.
env:
  episode_length_s: 2.0
task:
  one_target: true
