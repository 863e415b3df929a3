# @package _global_
# The shipped surrogate: paper-size network on the paper's dataset and split, data-parallel,
# logged to W&B (offline unless logger.wandb.offline=false).
#   python train.py experiment=paper data.data_dir=/path/to/shards
defaults:
  - override /data: paper
  - override /model: paper
  - override /trainer: ddp
  - override /logger: wandb
task_name: paper
trainer:
  max_epochs: 128
  precision: 32-true
callbacks:
  early_stopping:
    patience: 10
