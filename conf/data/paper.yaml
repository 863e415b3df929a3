# The paper's dataset: 3,392 samples split 3,072 / 256 / 64 (whole geometries per split,
# so the counts are met to within one geometry's samples).
defaults:
  - default
val: 256
test: 64
num_workers: 8
pin_memory: true
# Reading all 3,392 samples at 256 x 256 x 80 to check for NaN takes longer than an epoch;
# write_shard refuses NaN already, and a corrupt sample still raises naming itself when read.
check_finite: false
