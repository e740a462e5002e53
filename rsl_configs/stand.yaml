# stand: keep balance from randomised initial poses and pushes (identity action layer, k = 1).
# CPU-friendly defaults; on a GPU pass e.g. --device cuda:0 --num-envs 4096.
seed: 1
num_envs: 16
max_iterations: 50
action:
  name: identity  # actions/registry.py; raw PD targets (x the spec's action scale)
  chunk: 1  # frames per MDP step
# Start near action 0 (the standing pose): measured on the CPU with noise std 0.02, the initial policy keeps
# episodes 0.69 s long with rsl-rl's default output layer and 1.97 s with it scaled by 0.01.
actor_output_init_scale: 0.01
env:
  episode_length_s: 10.0
  scene:
    control_hz: 30.0
    substeps: 4
    nconmax: 96
    njmax: 480
    iterations: 20
    ls_iterations: 10
  termination:
    fall_height: 0.15
    contact: true
    contact_margin: 0.01
task:
  pose_noise: 0.05
  tilt_noise: 0.02
  push_interval_s: [2.0, 4.0]
  push_velocity: 0.5
runner:
  num_steps_per_env: 32
  save_interval: 25
  experiment_name: stand
  obs_groups:
    actor: [policy]
    critic: [critic]
algorithm:
  name: ppo  # rl/registry.py: ppo | bound_ppo | distill
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.0
  learning_rate: 3.0e-4
  max_grad_norm: 1.0
  schedule: adaptive
  desired_kl: 0.01
actor:
  class_name: MLPModel
  hidden_dims: [512, 256, 128]
  activation: elu
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    # Per-frame noise on PD targets is violent (x pi per hinge at 30 Hz). Measured on the CPU, 32 worlds, 8 s:
    # zero actions keep episodes 4.65 s long on average, noise std 0.02 -> 1.97 s, 0.05 -> 1.17 s.
    init_std: 0.02
critic:
  class_name: MLPModel
  hidden_dims: [512, 256, 128]
  activation: elu
  obs_normalization: true
