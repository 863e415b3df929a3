# @package campaign
# A two-geometry campaign on 32 x 16 x 16 grids, for tests and smoke runs.
name: tiny
out_dir: ${paths.dataset_dir}/${campaign.name}   # a rerun resumes
seed: 0
per_geometry: 2
speed_range: [1.0, 6.5]
shard_size: 2
part: 0
parts: 1
windtunnel:
  scenes: [scenario1]
  variants: 2
  dx: 0.25
  extent: [8.0, 4.0, 4.0]
  inflow: {z0: 0.002, z_ref: 1.0}
procedural:
  - scale: tunnel
    families: [towers]
    seeds: 1
    fixed_direction: 270.0
    inflow: {z0: 0.002, z_ref: 1.0}
