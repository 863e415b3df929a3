# @package _global_
# The shipped surrogate, data/models/surrogate_cpu_small.pt: cpu_small trained on this CPU on
# the wind-tunnel variants of the project's dataset (python simulate.py campaign=dataset), the
# grid plan.py uses for the tunnel scenes (40 x 24 x 24 at 0.125 m).
#   python train.py experiment=shipped
defaults:
  - override /model: cpu_small
  - override /logger: csv   # how the shipped model was trained; logger=wandb works offline too
task_name: shipped
data:
  data_dir: ${paths.root_dir}/datasets/dataset-v1
  dx: 0.125
  val: 0.1
  test: 0.1
  batch_size: 4
model:
  # A short CPU budget: ten times the paper's rate, chosen on the validation split.
  lr: 1.0e-3
trainer:
  max_epochs: 200
  max_time: "00:00:40:00"   # the wall-clock budget on 2 cores
callbacks:
  early_stopping:
    patience: 15
