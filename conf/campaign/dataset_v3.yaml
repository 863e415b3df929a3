# @package campaign
# dataset-v3: turbulent inlets (windplan.cfd.turbulence), the log-law floor, every sample run until its
# statistics converge (windplan.cfd.convergence) and carrying its sampling error (shard schema v2).
#   tunnel scale (40 x 24 x 24 at 0.125 m, wind from 270, the `tunnel` inlet preset):    620 samples
#     - the paper scenes' random variants (windtunnel.variant): 2 x 30 geometries
#     - procedural families (windplan.geometry.procedural):    7 families x 80 seeds
#   city scale (64 x 64 x 32 at 4 m, random wind directions, EN 1991-1-4 inlet):         401 samples
#     - OpenStreetMap: the 60 densest non-overlapping 120 m tiles of each extract x 2 directions
#     - procedural families at city scale:                     7 families x 23 seeds
# Held out of training (conf/experiment): the families courtyards and staggered, and the map tiles
# inside the default plan tiles. Run until converged: u and k relative sampling errors <= 1 % / 10 %
# (tunnel) and 3 % / 10 % (city: with the atmosphere's 20-40 % intensity and 10-25 s integral time, 1 %
# in u would take about 7x longer); a run that reaches its cap unconverged is kept, flagged `converged=0`
# with its errors (the surrogate's noise-aware loss weighs it by them).
#   python simulate.py campaign=dataset_v3 cfd.engine.options.threads=1 campaign.parts=2 campaign.part=<0|1>
#   (one per core; rerun the same command to resume)
name: dataset-v3
out_dir: ${paths.dataset_dir}/${campaign.name}   # a rerun resumes
seed: 0                       # the draws of dataset-v2 (same ids, speeds and directions where both have them)
per_geometry: 1
speed_range: [0.5, 6.5]       # [m/s]
shard_size: 8
part: 0
parts: 1
windtunnel:
  scenes: [scenario1, scenario2]
  variants: 30
  per_geometry: 1
  dx: 0.125
  extent: [5.0, 3.0, 3.0]
  inflow: {z0: 0.002, z_ref: 1.0, turbulence: tunnel}
  schedule: &tunnel_schedule
    flow_throughs: [60, 1, 0.02]      # cap, shortest start-up, sample interval [flow-throughs]
    converge: {targets: {u: 0.01, k: 0.1}, min_average: 2, batch: 0.125, batches: 16, on_unconverged: flag}
osm:
  files:
    - ${paths.data_dir}/osm/helsinki_centre.osm.pbf
    - ${paths.data_dir}/osm/kotka.osm.pbf
  tiles_per_file: 60
  tile_step: 120.0
  per_geometry: 2
  footprint: 120.0
  dx: 4.0
  shape: [64, 64, 32]
  storey_height: 3.0
  default_height: 9.0
  inflow: {z0: 0.5, z_ref: 10.0, turbulence: en1991}
  schedule: &city_schedule
    flow_throughs: [40, 1, 0.02]
    converge: {targets: {u: 0.03, k: 0.1}, min_average: 2, batch: 0.125, batches: 16, on_unconverged: flag}
procedural:
  - scale: tunnel
    families: [blocks, staggered, towers, canyons, courtyards, cylinders, mixed]
    seeds: 80
    fixed_direction: 270.0
    inflow: {z0: 0.002, z_ref: 1.0, turbulence: tunnel}
    schedule: *tunnel_schedule
  - scale: city
    families: [blocks, staggered, towers, canyons, courtyards, cylinders, mixed]
    seeds: 23
    inflow: {z0: 0.5, z_ref: 10.0, turbulence: en1991}
    schedule: *city_schedule
