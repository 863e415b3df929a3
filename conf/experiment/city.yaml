# @package _global_
# The shipped city-scale surrogate, data/models/surrogate_city.pt (model card: docs/surrogate.md):
# trained on this CPU on the 4 m part of dataset-v2 (OpenStreetMap tiles of Helsinki and Kotka at three
# wind directions each, and procedural city layouts). Held out whole, never trained on: the procedural
# families courtyards and staggered, and every map tile inside the default plan tile of each city (the
# densest 500 m footprint, which plan.py plans over), so that the plan-size check is on unseen streets.
#   python train.py experiment=city
#   python train.py experiment=city mode=eval ckpt_path=<run dir>/checkpoints/best.ckpt 'eval.split=[test,heldout]'
defaults:
  - override /model: cpu_small
  - override /logger: csv
task_name: city
data:
  data_dir: ${paths.dataset_dir}/dataset-v2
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
  max_time: "00:02:00:00"
callbacks:
  early_stopping:
    patience: 12
