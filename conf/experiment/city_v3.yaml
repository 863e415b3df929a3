# @package _global_
# The city-scale surrogate on dataset-v3 (python simulate.py campaign=dataset_v3: the EN 1991-1-4 turbulent
# inlet, the log-law floor, converged statistics with their sampling errors, shard schema v2), 64 x 64 x 32
# at 4 m. Held out whole, as for the shipped city model: the families courtyards and staggered, and the map
# tiles inside the default plan tile of each city. Not trained yet: dataset-v3 is being made.
#   python train.py experiment=city_v3
#   python train.py experiment=city_v3 ckpt_path=<run dir>/checkpoints/last.ckpt   # resume (optimizer, epoch, time)
#   python train.py experiment=city_v3 mode=eval ckpt_path=<run dir>/checkpoints/best.ckpt 'eval.split=[test,heldout]'
# plan.py uses it at the plan size (256 x 256 x 32) window by window, its inputs clipped to the training range
# (docs/surrogate.md#city-inference-at-the-plan-size).
defaults:
  - override /model: cpu_small
  - override /logger: csv
task_name: city_v3
threads: 1
data:
  data_dir: ${paths.dataset_dir}/dataset-v3
  dx: 4.0
  val: 0.1
  test: 0.1
  batch_size: 2
  heldout_families: [courtyards, staggered]
  heldout_geometries:   # the 120 m tiles of dataset-v2 inside the default 500 m plan tiles
    - helsinki_centre@386124,6672001
    - helsinki_centre@386004,6672001
    - helsinki_centre@385884,6672001
    - helsinki_centre@385764,6671761
    - helsinki_centre@386004,6671641
    - helsinki_centre@386124,6671641
    - helsinki_centre@386124,6671761
    - helsinki_centre@385884,6671881
    - helsinki_centre@386004,6671761
    - helsinki_centre@385884,6671641
    - helsinki_centre@385764,6671881
    - helsinki_centre@385764,6672001
    - helsinki_centre@386124,6671881
    - helsinki_centre@385764,6671641
    - helsinki_centre@386004,6671881
    - kotka@496956,6711339
    - kotka@496836,6711339
    - kotka@496836,6711219
    - kotka@497196,6711339
    - kotka@497196,6710979
    - kotka@497196,6711099
    - kotka@496956,6711099
  k_transform: sqrt
  cache: memory             # about 1.3 GiB for the train and val splits; refused in one line if it does not fit
model:
  lr: 1.0e-3
  plateau_patience: 4
  channels_last: true
  noise: inverse_variance
  noise_tau: 0.3
trainer:
  max_epochs: 200
  max_time: "00:03:00:00"
callbacks:
  early_stopping:
    patience: 12
