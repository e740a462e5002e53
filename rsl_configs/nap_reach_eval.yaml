# Hand-reaching evaluation: one target per episode, 2 s to reach it (0.2 s hold included); success rate = rate of
# targets reached.
base: nap_reach.yaml
env:
  episode_length_s: 2.0
task:
  one_target: true
