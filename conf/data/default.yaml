# Shards of the CFD stage (windplan.cfd.shards), split by geometry. The task sets
# `multiple` from the model's depth.
_target_: windplan.data.datamodule.ShardDataModule
data_dir: ${paths.data_dir}/cfd
grid: null              # [X, Y, Z] to crop/pad every sample to; null: pad to the network's multiple
val: 0.1                # fraction of samples in [0, 1), or a sample count
test: 0.1
seed: 0                 # split seed, apart from the training seed so sweeps keep one split
batch_size: 1
num_workers: 0
augment: true           # mirror y, negate v (a symmetry of the flow problem)
stats_max_samples: 256
check_finite: true      # read every array once at setup, skip NaN samples with a warning
dx: null                # [m] keep only samples of this spacing (a campaign may mix city and tunnel)
heldout_families: []    # geometry families held out whole (split `heldout`), e.g. [courtyards, staggered]
heldout_geometries: []  # glob patterns of geometry ids held out too, e.g. ['helsinki_centre@3859*']
k_transform: linear     # the network's k target: linear (k/U^2) or sqrt (sqrt(k)/U)
cache: auto             # train/val decompressed in memory: auto (if <= half the free memory), memory, none
