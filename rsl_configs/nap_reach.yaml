# Agile hand reaching (envs/tasks/reach.py): right-hand targets within 1 m, 0.4-2.0 m high, changed every 1-2 s
# or when reached; k = 4 (paper). Evaluation: the overlay eval_reach.yaml (one target per episode).
base: nap_base.yaml
action:
  chunk: 4
runner:
  experiment_name: nap_reach
task:
  target_interval_s: [1.0, 2.0]
