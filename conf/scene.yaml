# Build a scene and write its pictures and arrays:  python scene.py scenario=helsinki
defaults:
  - _self_
  - paths: default
  - scenario: scenario1

# Rotate into the model frame of a wind from this bearing [deg, meteorological]; null keeps
# the scenario's own wind_from_deg.
wind_from_deg: null
# For OSM scenarios: list the candidate tiles of the file (densest first) instead of cutting one.
list_tiles: false
# How many candidate tiles to print with list_tiles=true.
top_tiles: 10

hydra:
  run:
    dir: ${paths.log_dir}/scene/${scenario.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.log_dir}/scene-multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
