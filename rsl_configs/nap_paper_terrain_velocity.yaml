# The paper's PPO sizes for velocity control on terrain: 1536 worlds, mini-batch 16384, 6 epochs
# (1536 x 32 = 49 152 samples an iteration, 3 mini-batches x 6 epochs = 18 gradient steps). An overlay:
#   python scripts/train.py --task velocity --config rsl_configs/nap_terrain_velocity.yaml \
#       --overlay rsl_configs/nap_paper_terrain_velocity.yaml
num_envs: 1536
algorithm:
  mini_batch_size: 16384
  num_learning_epochs: 6
