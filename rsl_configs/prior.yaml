# The diffusion prior (scripts/train_prior.py): docs/method.md section 5.
#   python scripts/train_prior.py --data runs/dataset/<name> [--device cuda:0 --max-minutes 9]
seed: 0
preset: small  # width 256, depth 4, heads 4 (3.4 M parameters); paper: 12 x 768 x 8 (67 M); tiny: tests
window: 32  # tokens per window (33 frames: z_t with s_{t+1})
stride: 10
batch_size: 512
learning_rate: 1.0e-4
weight_decay: 1.0e-4
warmup_steps: 10000
max_steps: 200000
grad_clip: 1.0
ema: 0.0
save_every: 2000
log_every: 100
