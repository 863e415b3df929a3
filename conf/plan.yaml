# Wind-aware flight plans:
#   python plan.py                                   # scenario 1: shipped surrogate and the naive baseline
#   python plan.py source=cfd start=[0.7,2.0,0.8] goal=[3.3,1.0,0.8]
#   python plan.py compare=true                      # surrogate, CFD and naive, judged on the CFD field
#   python plan.py scenario=scenario2 challenge=paper challenge.w2=3   # the paper's Eq. 1, re-weighted
defaults:
  - _self_
  - paths: default
  - hydra: default
  - scenario: scenario1
  - challenge: auto
  - vehicle: crazyflie_brushless
  - planner: default

task_name: plan
run_name: ${task_name}/${scenario.name}   # outputs/plan/<scenario>/<time>

source: null            # surrogate | cfd | naive; null = surrogate and naive (the shipped default)
compare: false          # all three sources
start: ${scenario.start}   # [x, y, z] m: the scene's metres, tile-local for city scenarios (see conf/scenario/helsinki.yaml)
goal: ${scenario.goal}
start_lonlat: null        # city scenarios: [lon, lat, alt] (WGS 84 degrees, metres above the ground) instead of start
goal_lonlat: null
speed: ${scenario.speed}                  # [m/s]
wind_from_deg: ${scenario.wind_from_deg}  # [deg], meteorological
checkpoint: ${oc.select:scenario.checkpoint,null}   # the scenario's surrogate (its spacing); checkpoint=<file> overrides
# The CFD wind of the scene (a flow shard from simulate.py); plans are judged on it when present.
cfd_flow: ${paths.data_dir}/flows/${scenario.name}.h5
judge_on_cfd: true
# Map tiles only: plan_<source>.geojson, .plan (QGroundControl) and .waypoints (QGC WPL 110).
export:
  firmware: px4           # px4 | ardupilot: the .plan file's firmwareType
  land: false             # end the mission with a landing at the goal (default: hover there)
  ground_altitude_m: null # the ground's height [m] (ellipsoidal for GeoJSON, AMSL for home); null: heights above ground
