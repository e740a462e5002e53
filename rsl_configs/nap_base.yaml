# What the four NaP tasks share (nap_<task>.yaml sets the task, its episode and chunk): the policy's action is
# the initial noise of the frozen diffusion prior (action layer "nap"), trained by PPO with the bound loss.
# PPO settings are the paper's (Table 7 and Eq. 8: docs/method.md section 6).
# CPU-sized by default; on a GPU e.g. --device cuda:0 --num-envs 4096 (the mini-batch stays 4096 samples).
#   python scripts/train.py --task goal [--device cuda:0 --num-envs 4096 --max-minutes 9]
seed: 1
num_envs: 8
max_iterations: 20000
# rsl-rl has no value normalisation (rl_games, the paper's PPO, does): true divides rewards by the running std of
# the discounted return (rl/vecenv.py). Which trains better is a GPU comparison still to run (docs/nap.md).
reward_normalization: false
action:
  name: nap
  chunk: 8  # k: 8 on flat ground, 4 for hand reaching and on terrain (paper)
  prior: runs/prior/small  # scripts/train_prior.py (a run folder: its newest model_N.pt; or a file)
  latent: runs/distill/gpu  # the latent model (scripts/train.py --task distill) whose decoder made the dataset
  ddim_steps: 5
  schedule: autoregressive  # the author's fork's default (docs/nap.md); full_sequence: k times fewer calls
  history: 4
  noise: state_latent  # latent_only: the paper's ablation
env:
  episode_length_s: 10.0
  scene:
    control_hz: 30.0
    substeps: 4
    # Episodes go on after a fall here (pelvis rule), so most worlds may lie on the ground at once: 100 worlds of a
    # far-goal policy, 95% down, needed 97 broadphase pairs a world, and the pooled buffer's overflow ends every
    # world's episode (docs/chain.md, "The third window"). 160 holds them (nap_newton/sim/scene.py).
    nconmax: 160
    njmax: 480
    iterations: 20
    ls_iterations: 10
  termination:
    fall_height: 0.15  # paper: pelvis below 0.15 m
    contact: false  # the paper terminates on the pelvis height only (getting up again is allowed)
runner:
  num_steps_per_env: 32  # horizon, in MDP steps (chunks)
  save_interval: 50
  experiment_name: nap
  obs_groups:
    actor: [policy]
    critic: [critic]
algorithm:
  name: bound_ppo  # PPO with the paper's bound loss (rl/ppo.py)
  bound_loss_coef: 10.0
  action_bound: 1.0
  num_learning_epochs: 8
  mini_batch_size: 4096  # paper; num_mini_batches = num_envs x 32 / 4096 (CPU sizes override it below 4096)
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 5.0
  entropy_coef: 0.0
  learning_rate: 2.0e-5
  schedule: fixed
  max_grad_norm: 50.0
  use_clipped_value_loss: false
actor:
  class_name: nap_newton.rl.models:LayerNormMLPModel
  hidden_dims: [2048, 1024, 512]
  activation: swish  # SiLU
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 0.37  # rl_games' fixed log-std -1
    learn_std: false
critic:
  class_name: nap_newton.rl.models:LayerNormMLPModel
  hidden_dims: [2048, 1024, 512]
  activation: swish
  obs_normalization: true
