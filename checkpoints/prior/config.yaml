# stage 'prior' of rsl_configs/chain.yaml (base prior.yaml); written by scripts/chain.py
seed: 0
preset: small
window: 32
stride: 10
batch_size: 512
learning_rate: 0.0001
weight_decay: 0.0001
warmup_steps: 1000
max_steps: 200000
grad_clip: 1.0
ema: 0.0
save_every: 1000
log_every: 100
