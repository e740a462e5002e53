# track: follow motion-library clips (PHC-style tracker). CPU-friendly defaults; on a GPU:
#   python scripts/train.py --task track --device cuda:0 --num-envs 4096 --max-minutes 9   (then --resume RUN)
seed: 1
num_envs: 16
max_iterations: 50
action:
  name: identity  # actions/registry.py; raw PD targets (x the spec's action scale)
  chunk: 1  # frames per MDP step
env:
  episode_length_s: 300.0  # clips end episodes (a time-out) long before this
  scene:
    control_hz: 30.0
    substeps: 4
    nconmax: 96
    njmax: 480
    iterations: 20
    ls_iterations: 10
  termination:
    fall_height: 0.15
    contact: false  # tracking judges by the body position error; hands and knees may touch (PHC)
    contact_margin: 0.01
task:
  motion_library: runs/motion/cmu.npz
  exclude_flags: ["off the ground plane"]
  future_frames: [1]
  max_error: 0.25
  # PD targets = reference joint angles (next frame) + action * scale: action 0 is open-loop reference PD.
  # Measured on the CPU, 16 worlds, iterations 5-40: mean episode 12.8-14.1 frames and mean body error
  # 0.127-0.134 m, against 7.2-8.3 frames and 0.172-0.175 m with absolute targets.
  residual_actions: true
runner:
  num_steps_per_env: 32
  save_interval: 50
  experiment_name: track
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
  learning_rate: 2.0e-4
  max_grad_norm: 1.0
  schedule: adaptive
  desired_kl: 0.01
actor:
  class_name: MLPModel
  hidden_dims: [1024, 512, 256]
  activation: swish  # SiLU
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 0.05
critic:
  class_name: MLPModel
  hidden_dims: [1024, 512, 256]
  activation: swish  # SiLU
  obs_normalization: true
