# Continue a CPU `stand` run with larger, gentler PPO updates (docs/training_notes.md): 64 worlds
# (2048 samples per update instead of 1024) and half the KL target of the adaptive learning rate, which damps
# the success-rate swings of the 32-world run. Use with --config and --resume.
base: stand.yaml
num_envs: 64
runner:
  save_interval: 50
algorithm:
  desired_kl: 0.005
