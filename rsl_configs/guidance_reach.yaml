# Baseline: test-time guidance (UniPhys-style) on the NaP prior: random initial noise, the gradient of the task's
# cost on the predicted chunk at every DDIM step (actions/guidance.py). No training: evaluate with
#   python scripts/play.py --task reach --config rsl_configs/guidance_reach.yaml --policy zero --episodes 1000
base: nap_reach.yaml
action:
  name: guidance
  schedule: full_sequence  # the sweep (scripts/sweep_guidance.py) tries both
  scale: 1.0  # x0' = x0 - scale * d cost / d x_k
  candidates: 1  # noises per world; the cheapest chunk is kept
runner:
  experiment_name: guidance_reach
