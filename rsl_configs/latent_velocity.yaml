# Baseline: latent PPO (PULSE-style): the action is a residual on the learned prior's mean z, decoded every frame
# by the frozen decoder of the latent model (action layer "latent"), with the task's reward and the NaP PPO
# settings (rsl_configs/nap_base.yaml).
base: nap_velocity.yaml
action:
  _replace: true
  name: latent
  chunk: 1
  checkpoint: runs/distill/gpu  # the same latent model the prior's dataset came from
  residual_on_prior: true
runner:
  experiment_name: latent_velocity
