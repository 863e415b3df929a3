# @package campaign
# The project's own dataset: OSM tiles of Helsinki and Kotka and wind-tunnel variants, all on
# 64 x 64 x 24 grids. City tiles at the paper's 4 m spacing (a 120 m footprint in a
# 256 m x 256 m x 96 m domain); tunnel variants at 0.125 m (8 m x 8 m x 3 m).
#   python simulate.py campaign=dataset                       # resumable; rerun to continue
#   python simulate.py -m campaign=dataset campaign.parts=4 'campaign.part=range(4)' hydra/launcher=submitit_local
name: dataset-64x64x24
out_dir: ${paths.root_dir}/datasets/${campaign.name}
seed: 0
per_geometry: 3
speed_range: [0.0, 6.5]       # [m/s], the paper's range
shard_size: 8
part: 0
parts: 1
osm:
  files:
    - ${paths.data_dir}/osm/helsinki_centre.osm.pbf
    - ${paths.data_dir}/osm/kotka.osm.pbf
  tiles_per_file: 24          # the densest candidate tiles of each file
  footprint: 120.0            # [m]; buildings are cut at its edge so every wind has free inlet and outlet planes
  dx: 4.0                     # [m], the paper's spacing
  shape: [64, 64, 24]
  storey_height: 3.0
  default_height: 9.0
  inflow: {z0: 0.5, z_ref: 10.0}
windtunnel:
  scenes: [scenario1, scenario2]
  variants: 10
  dx: 0.125                   # [m]
  extent: [8.0, 8.0, 3.0]     # [m] -> 64 x 64 x 24
  inflow: {z0: 0.002, z_ref: 1.0}
