# A helsinki_centre OpenStreetMap tile (data/osm/, © OpenStreetMap contributors, ODbL) for city planning:
# the buildings of the paper's 500 m x 500 m footprint, cut at the footprint square, in 256 x 256 x 32
# cells at 4 m (1024 m x 1024 m x 128 m; the city surrogate is trained on 32-cell-high samples at 4 m).
#   python plan.py scenario=helsinki                      # city surrogate and flow-naive plans, default start and goal
#   python plan.py scenario=helsinki start_lonlat=[lon,lat,alt] goal_lonlat=[lon,lat,alt]   # alt above ground [m]
kind: osm
name: helsinki_centre
file: ${paths.data_dir}/osm/helsinki_centre.osm.pbf
centre: null          # tile centre [x, y] in the file's UTM CRS [m]; null = the densest tile
centre_lonlat: null   # or the centre as [lon, lat] [deg]
footprint: 500.0      # [m] side of the square whose buildings (by centroid) are kept
clip: true            # cut them at the square: free inlet and outlet planes for the CFD at every wind direction
dx: 4.0
shape: [256, 256, 32]
storey_height: 3.0    # [m] per building:levels
default_height: 9.0   # [m] for buildings with neither height nor levels
keep_roofs: false     # building=roof canopies are skipped by default
wind_from_deg: 270
speed: 5.0
checkpoint: ${paths.data_dir}/models/surrogate_city.pt   # the 4 m surrogate plan.py uses here (checkpoint= overrides)
checkpoint_train: python train.py experiment=city         # how to make it (named when it is missing)
# Flights are given in tile-local metres: x east and y north of the tile centre, z above the ground.
corridor: null        # {lo: [x, y, z], hi: [x, y, z]}; null = the footprint square from auto.floor_m to auto.ceiling_m
start: null           # [x, y, z]; null = the default rule below (or plan.py start_lonlat=[lon, lat, alt])
goal: null
auto:
  floor_m: 10.0               # above street furniture and most trees, which the map lacks
  ceiling_m: 100.0            # below the 120 m open-category limit and 28 m below the model's free-slip lid
  endpoint_altitude_m: 20.0   # default start and goal: this high, near the SW and NE corners of the corridor,
  endpoint_inset_m: 50.0      # this far inside it, snapped to the nearest cell with a clear column to the ground
# Inflow log law (Richards & Hoxey) over a city: urban roughness, reference at 10 m.
inflow:
  z0: 0.5               # [m] roughness length
  z_ref: 10.0           # [m] height where the profile equals `speed`
  turbulence: en1991    # the atmosphere of EN 1991-1-4 over z0 (windplan.cfd.turbulence; null = laminar)
proximity_sigma_m: 8.0    # [m] width of the challenge's obstacle-proximity kernel
clearance_m: 2.0          # [m] kept from buildings and the floor
v_max: 5.0                # [m/s] a small multicopter's cruise in a city
a_max: 2.0                # [m/s^2]
poly4d_error_m: null      # city-scale flights do not fit a Crazyflie's 31 pieces: no Poly4D export
