# Build a scene and write its pictures and arrays:  python scene.py scenario=helsinki
defaults:
  - _self_
  - paths: default
  - hydra: default
  - scenario: scenario1

task_name: scene
run_name: ${task_name}/${scenario.name}  # outputs/scene/<scenario>/<time>

# Rotate into the model frame of a wind from this bearing [deg, meteorological]; null keeps
# the scenario's own wind_from_deg.
wind_from_deg: null
# For OSM scenarios: list the candidate tiles of the file (densest first) instead of cutting one.
list_tiles: false
# How many candidate tiles to print with list_tiles=true.
top_tiles: 10
