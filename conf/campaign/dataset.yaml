# @package campaign
# The project's dataset, dataset-v2: many geometries, few speeds each (at these LES settings the CFD is
# Reynolds-independent: a sample at 2 m/s equals the 4 m/s one rescaled, so new geometries and wind
# directions teach the surrogate more than new speeds).
#   tunnel scale (40 x 24 x 24 at 0.125 m, wind from 270):   900 samples
#     - the paper scenes' random variants (windtunnel.variant): 2 x 50 geometries x 2 speeds
#     - procedural families (windplan.geometry.procedural):    7 families x 100 seeds
#   city scale (64 x 64 x 32 at 4 m, random wind directions): 640 samples
#     - OpenStreetMap: the 60 densest non-overlapping 120 m tiles of each extract x 3 directions
#     - procedural families at city scale:                     7 families x 40 seeds
# Its engine settings are not today's defaults: regenerate it with the bounce-back floor (its sections have
# no inflow turbulence, so their inlets are laminar as then):
#   python simulate.py campaign=dataset 'schedule.flow_throughs=[4,2,0.02]' cfd.engine.options.floor=no_slip   # resumable
#   python simulate.py -m campaign=dataset 'schedule.flow_throughs=[4,2,0.02]' cfd.engine.options.floor=no_slip \
#       campaign.parts=2 'campaign.part=0,1' \
#       hydra/launcher=submitit_local                                                  # both cores
name: dataset-v2
out_dir: ${paths.dataset_dir}/${campaign.name}   # a rerun resumes
seed: 0
per_geometry: 1
speed_range: [0.5, 6.5]       # [m/s]: the paper's 0-6.5, without the trivial still air (exact zeros)
shard_size: 8
part: 0
parts: 1
windtunnel:
  scenes: [scenario1, scenario2]
  variants: 50
  per_geometry: 2
  dx: 0.125                   # [m], windtunnel.PLANNING_DX
  extent: [5.0, 3.0, 3.0]     # [m], the tunnel -> 40 x 24 x 24
  inflow: {z0: 0.002, z_ref: 1.0}
osm:
  files:
    - ${paths.data_dir}/osm/helsinki_centre.osm.pbf
    - ${paths.data_dir}/osm/kotka.osm.pbf
  tiles_per_file: 60          # the densest candidate tiles of each file
  tile_step: 120.0            # [m] = footprint: tiles share no building, so held-out tiles are unseen areas
  per_geometry: 3             # wind directions per tile
  footprint: 120.0            # [m]; buildings are cut at its edge so every wind has free inlet and outlet planes
  dx: 4.0                     # [m], the paper's spacing
  shape: [64, 64, 32]         # 256 m x 256 m x 128 m
  storey_height: 3.0
  default_height: 9.0
  inflow: {z0: 0.5, z_ref: 10.0}
procedural:
  - scale: tunnel
    families: [blocks, staggered, towers, canyons, courtyards, cylinders, mixed]
    seeds: 100
    fixed_direction: 270.0    # the fans blow along +x
    inflow: {z0: 0.002, z_ref: 1.0}
  - scale: city
    families: [blocks, staggered, towers, canyons, courtyards, cylinders, mixed]
    seeds: 40
    inflow: {z0: 0.5, z_ref: 10.0}
