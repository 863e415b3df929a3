# @package _global_
# The shipped tunnel-scale surrogate, data/models/surrogate_tunnel.pt (model card: docs/surrogate.md):
# trained on this CPU on the 0.125 m part of dataset-v2 (python simulate.py campaign=dataset), on the
# grid plan.py uses for tunnel scenes (40 x 24 x 24). Two procedural families never enter training:
# they are the held-out test of generalisation to unseen shapes.
#   python train.py experiment=tunnel                       # writes <run dir>/surrogate.pt
#   python train.py experiment=tunnel mode=eval ckpt_path=<run dir>/checkpoints/best.ckpt 'eval.split=[test,heldout]'
defaults:
  - override /model: cpu_small
  - override /logger: csv   # how the shipped model was trained; logger=wandb works offline too
task_name: tunnel
data:
  data_dir: ${paths.dataset_dir}/dataset-v2
  dx: 0.125
  val: 0.1
  test: 0.1
  batch_size: 4
  heldout_families: [courtyards, staggered]
  k_transform: sqrt        # sqrt(k)/U: k nl2 1.18 vs 2.83 (linear) after 8 epochs, others equal
model:
  lr: 1.0e-3
  plateau_patience: 4
  channels_last: true      # channels_last_3d: 1.1-1.3x per step at one thread (bench/training.py)
# One torch thread: on these two shared cores two threads wait on each other at every operation
# (bench/training.py: one thread is several times faster per step whenever other work runs).
threads: 1
trainer:
  max_epochs: 200
  max_time: "00:02:30:00"   # the wall-clock budget on 2 shared cores
callbacks:
  early_stopping:
    patience: 12
