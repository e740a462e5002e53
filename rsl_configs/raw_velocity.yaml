# Baseline: raw PPO on the 69 PD targets (identity layer, one frame per step) with the task's reward and
# the NaP PPO settings (rsl_configs/nap_base.yaml); the policy starts near action 0 (the standing pose).
base: nap_velocity.yaml
action:
  _replace: true
  name: identity
  chunk: 1
actor_output_init_scale: 0.01
runner:
  experiment_name: raw_velocity
actor:
  distribution_cfg:
    init_std: 0.05  # per-frame noise on PD targets is violent (rsl_configs/stand.yaml measures it)
    learn_std: true
