# @package _global_
# A real training run on a synthetic dataset written into the run directory (no CFD
# data needed): python train.py experiment=smoke
task_name: smoke
synthetic:
  n_geometries: 8
  speeds: [2.0, 5.0]
  grid: [32, 32, 16]
  dx: 4.0
  wind_from_deg: [270.0, 180.0]
data:
  data_dir: ${paths.output_dir}/synthetic
  val: 0.25
  test: 0.25
trainer:
  max_epochs: 3
