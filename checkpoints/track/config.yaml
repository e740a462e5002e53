# stage 'track': rsl_configs/track.yaml at 05662d9 with --num-envs 4096 (scripts/device/gpu_session.sh track, 2026-12-17 H200)
seed: 1
num_envs: 4096
max_iterations: 50
action:
  name: identity
  chunk: 1
env:
  episode_length_s: 300.0
  scene:
    control_hz: 30.0
    substeps: 4
    nconmax: 96
    njmax: 480
    iterations: 20
    ls_iterations: 10
  termination:
    fall_height: 0.15
    contact: false
    contact_margin: 0.01
task:
  motion_library: runs/motion/cmu.npz
  exclude_flags:
  - off the ground plane
  future_frames:
  - 1
  max_error: 0.25
  residual_actions: true
runner:
  num_steps_per_env: 32
  save_interval: 50
  experiment_name: track
  obs_groups:
    actor:
    - policy
    critic:
    - critic
algorithm:
  name: ppo  # (written as class_name: PPO before the algorithm registry of 2026-12-17; the same settings)
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.0
  learning_rate: 0.0002
  max_grad_norm: 1.0
  schedule: adaptive
  desired_kl: 0.01
actor:
  class_name: MLPModel
  hidden_dims:
  - 1024
  - 512
  - 256
  activation: swish
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 0.05
critic:
  class_name: MLPModel
  hidden_dims:
  - 1024
  - 512
  - 256
  activation: swish
  obs_normalization: true
