# distill: the tracker (teacher: its actor, as configured in track.yaml) distilled online into the latent action
# model (encoder, learned prior, decoder; z = 32). PULSE's loss and beta schedule, DAgger: the student acts.
#   python scripts/train.py --task distill --teacher runs/track/<run> [--device cuda:0 --num-envs 3072]
base: track.yaml
num_envs: 16
max_iterations: 50
task:
  # the student learns absolute actions (no reference at run time): the env applies them as they are, and the
  # teacher's residual labels get the reference offset added (the "pd_offset" group)
  residual_actions: false
  offset_observation: true
  perturb_fraction: 0.2  # starts with hinge noise and a root kick, so recoveries are labelled too
runner:
  num_steps_per_env: 32
  save_interval: 50
  experiment_name: distill
  obs_groups:
    student: [policy]
    teacher: [policy]
algorithm:
  _replace: true  # not track.yaml's PPO section: distillation's own keys (rl/distill.py)
  name: distill
  preset: small  # reference: PULSE's sizes (encoder/prior [1536, 1024, 512], decoder [3096, 2048, 1024])
  learning_rate: 5.0e-4
  num_learning_epochs: 6
  num_mini_batches: 4
  max_grad_norm: 50.0
  loss:
    ar1_weight: 0.005
    ar1_rho: 0.99
    beta: {start: 0.01, end: 0.001, hold: 2500, until: 5000}
