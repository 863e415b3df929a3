# @package campaign
# The project's own dataset: wind-tunnel variants on the planning grid of the tunnel scenes
# (40 x 24 x 24 at 0.125 m over 5 m x 3 m x 3 m), then OSM tiles of Helsinki and Kotka at the
# paper's 4 m spacing (a 120 m footprint in a 256 m x 256 m x 96 m domain, 64 x 64 x 24).
#   python simulate.py campaign=dataset                       # resumable; rerun to continue
#   python simulate.py -m campaign=dataset campaign.parts=4 'campaign.part=range(4)' hydra/launcher=submitit_local
name: dataset-v1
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
  variants: 40
  dx: 0.125                   # [m], windtunnel.PLANNING_DX
  extent: [5.0, 3.0, 3.0]     # [m], the tunnel -> 40 x 24 x 24
  inflow: {z0: 0.002, z_ref: 1.0}
