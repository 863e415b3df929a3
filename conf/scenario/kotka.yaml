# A kotka OpenStreetMap tile (data/osm/, © OpenStreetMap contributors, ODbL) in the paper's
# volume: buildings of a 500 m x 500 m footprint in 256 x 256 x 80 cells at 4 m.
kind: osm
name: kotka
file: ${paths.data_dir}/osm/kotka.osm.pbf
centre: null          # tile centre [x, y] in the file's UTM CRS [m]; null = the densest tile
centre_lonlat: null   # or the centre as [lon, lat] [deg]
footprint: 500.0      # [m] side of the square whose buildings (by centroid) are kept
dx: 4.0
shape: [256, 256, 80]
storey_height: 3.0    # [m] per building:levels
default_height: 9.0   # [m] for buildings with neither height nor levels
keep_roofs: false     # building=roof canopies are skipped by default
wind_from_deg: 270
speed: 5.0
corridor: null
start: null
goal: null
# Inflow log law (Richards & Hoxey) over a city: urban roughness, reference at 10 m.
inflow:
  z0: 0.5               # [m] roughness length
  z_ref: 10.0           # [m] height where the profile equals `speed`
proximity_sigma_m: 8.0    # [m] width of the challenge's obstacle-proximity kernel
clearance_m: 2.0          # [m] kept from buildings and the floor
poly4d_error_m: null      # city-scale flights do not fit a Crazyflie's 31 pieces: no Poly4D export
