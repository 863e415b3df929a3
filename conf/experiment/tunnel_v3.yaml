# @package _global_
# The tunnel-scale surrogate on dataset-v3 (python simulate.py campaign=dataset_v3: turbulent inlet, the
# log-law floor, every sample averaged until converged and carrying its sampling errors, shard schema v2),
# on the grid plan.py uses for tunnel scenes (40 x 24 x 24). Not trained yet: dataset-v3 is being made.
#   python train.py experiment=tunnel_v3                                            # writes <run dir>/surrogate.pt
#   python train.py experiment=tunnel_v3 ckpt_path=<run dir>/checkpoints/last.ckpt  # resume (optimizer, epoch, time)
#   python train.py experiment=tunnel_v3 mode=eval ckpt_path=<run dir>/checkpoints/best.ckpt 'eval.split=[test,heldout]'
# Every eval error is reported beside the targets' noise floor (docs/surrogate.md#noise-aware-training-and-evaluation).
defaults:
  - override /model: cpu_medium   # width 16: better than width 8 at epoch 2 on dataset-v2; affordable at one thread
  - override /logger: csv
task_name: tunnel_v3
threads: 1                  # one torch thread on the shared cores (bench/training.py)
data:
  data_dir: ${paths.dataset_dir}/dataset-v3
  dx: 0.125
  val: 0.1
  test: 0.1
  batch_size: 4
  heldout_families: [courtyards, staggered]
  k_transform: sqrt
  cache: memory             # about 0.3 GiB for the train and val splits; refused in one line if it does not fit
model:
  lr: 1.0e-3
  plateau_patience: 4
  channels_last: true
  noise: inverse_variance   # cells weighted by 1 / (1 + (se / noise_tau)^2): converged cells alike, flagged ones less
  noise_tau: 0.3            # bench/noise_loss.py: 0.3 and 1.0 equal plain mse within the seed spread, 0.1 is worse
trainer:
  max_epochs: 200
  max_time: "00:03:00:00"   # the wall-clock budget on 2 shared cores; resume with ckpt_path to go on
callbacks:
  early_stopping:
    patience: 12
