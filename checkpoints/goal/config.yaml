# stage 'goal' of rsl_configs/chain.yaml (base nap_goal.yaml); written by scripts/chain.py
seed: 1
num_envs: 4096
max_iterations: 20000
reward_normalization: false
action:
  name: nap
  chunk: 8
  prior: checkpoints/prior/model.pt
  latent: checkpoints/distill/model.pt
  ddim_steps: 5
  schedule: autoregressive
  history: 4
  noise: state_latent
env:
  episode_length_s: 10.0
  scene:
    control_hz: 30.0
    substeps: 4
    nconmax: 160
    njmax: 480
    iterations: 20
    ls_iterations: 10
  termination:
    fall_height: 0.15
    contact: false
runner:
  num_steps_per_env: 32
  save_interval: 10
  experiment_name: nap_goal
  obs_groups:
    actor:
    - policy
    critic:
    - critic
algorithm:
  name: bound_ppo
  bound_loss_coef: 10.0
  action_bound: 1.0
  num_learning_epochs: 8
  mini_batch_size: 4096
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 5.0
  entropy_coef: 0.0
  learning_rate: 2.0e-05
  schedule: fixed
  max_grad_norm: 50.0
  use_clipped_value_loss: false
actor:
  class_name: nap_newton.rl.models:LayerNormMLPModel
  hidden_dims:
  - 2048
  - 1024
  - 512
  activation: swish
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 0.37
    learn_std: false
critic:
  class_name: nap_newton.rl.models:LayerNormMLPModel
  hidden_dims:
  - 2048
  - 1024
  - 512
  activation: swish
  obs_normalization: true
task:
  pose: zero  # trained from the zero pose (the default before the rest pose, 2026-12-22 evening)
  goal_distance:
  - 0.0
  - 6.0
  goal_angle_deg: 180.0
