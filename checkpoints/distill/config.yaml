# stage 'distill' of rsl_configs/chain.yaml (base distill.yaml); written by scripts/chain.py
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
  residual_actions: false
  offset_observation: true
  perturb_fraction: 0.2
  categories:
  - walk
  - turn
  - run
  - start/stop
  - sit
runner:
  num_steps_per_env: 32
  save_interval: 25
  experiment_name: distill
  obs_groups:
    actor:
    - policy
    critic:
    - critic
    student:
    - policy
    teacher:
    - policy
algorithm:
  name: distill
  preset: small
  learning_rate: 0.0005
  num_learning_epochs: 6
  num_mini_batches: 4
  max_grad_norm: 50.0
  loss:
    ar1_weight: 0.005
    ar1_rho: 0.99
    beta:
      start: 0.01
      end: 0.001
      hold: 2500
      until: 5000
  model:
    encoder_dims:
    - 512
    - 256
    prior_dims:
    - 512
    - 256
    decoder_dims:
    - 1024
    - 512
  teacher: checkpoints/track/model.pt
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
