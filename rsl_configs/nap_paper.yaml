# The paper's PPO sizes for the flat NaP tasks (supplementary table): 256 worlds, mini-batch 4096, 8 epochs:
# 256 x 32 = 8192 samples an iteration, 2 mini-batches x 8 epochs = 16 gradient steps. An overlay:
#   python scripts/train.py --task goal --overlay rsl_configs/nap_paper.yaml [--device cuda:0]
# The default (nap_base.yaml: 4096 worlds, the same mini-batch and epochs) makes 32 x 8 = 256 gradient steps of
# 131 072 samples an iteration: a GPU's worlds are cheap, so it samples 16x more per iteration (docs/nap.md).
num_envs: 256
algorithm:
  mini_batch_size: 4096
  num_learning_epochs: 8
