# Fly plans and score the flights as the paper does:
#   python plan.py compare=true                            # writes plan_{surrogate,cfd,naive}.json
#   python fly.py plan=<that run dir> backend=sim trials=3  # every plan, 3 simulated trials each
#   python fly.py plan=<plan.json> backend=null             # perfect tracking (a reference)
#   python fly.py plan=<plan.json> backend=cflib backend.uri=radio://0/80/2M/E7E7E7E7E7   # a real Crazyflie
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: fly            # outputs/<task_name>/<time> (conf/hydra/default.yaml)

backend: sim      # null (perfect tracking) | sim (rotorpy in the CFD wind) | cflib (a real Crazyflie)
plan: null        # a plan file from plan.py, or a plan.py run directory (every plan_*.json in it)
trials: 3         # flights per plan; trial i of every plan uses seed + i
seed: 0
workers: 1        # simulated trials in parallel processes (the cflib backend always flies one at a time)
# The CFD wind the flights meet and are scored on; null: the one the plan records, else data/flows/<scenario>.h5.
cfd_flow: null
geofence_margin_m: 0.3   # [m] the fence is the plan's corridor grown by this, clipped to the scene
log_rate_hz: 100.0       # [Hz] flight-log rate (the cflib backend logs at least 50 Hz)

# Options of each backend (plain arguments of its class): e.g. backends.sim.turbulence=false
backends:
  "null": {}
  # rotorpy's Crazyflie 2.1 Brushless through the CFD wind (windplan.flight.sim.SimBackend).
  sim:
    sim_rate_hz: 500.0          # [Hz] integration rate: rotorpy's 100 Hz default chatters, 500 Hz and 1 kHz agree
    turbulence: true            # seeded OU gusts of variance (2/3) k per component; false: the mean field only
    length_scale_m: null        # [m] fixed gust length scale; null: mixing length kappa * distance to floor/buildings
    max_length_scale_m: null    # [m] cap on that mixing length; null: the backend's default
    vehicle_radius_m: 0.08      # [m] prop-guard radius: arm 0.043 + propeller 0.0275 + guard
    foot_m: 0.03                # [m] lowest point below the rotor plane
    position_ki: [4.0, 4.0, 8.0]           # [1/s^3] position integral gain (x, y, z); 0 turns it off
    integral_limit_m_s2: [6.0, 6.0, 4.0]   # [m/s^2] anti-windup clamp of the integral's acceleration
    settle_s: 2.0               # [s] hover at the start in the wind before the trajectory starts
    landing_speed_m_s: 0.3      # [m/s] fail-safe descent speed
    tracking_lost_at_s: null    # [s] fault injection: tracking lost at this time, the vehicle lands
  # A real Crazyflie over a Crazyradio, motion capture streamed as external pose
  # (windplan.flight.cflib.CflibBackend). Try backends.cflib.dry_run=true first.
  cflib:
    uri: radio://0/80/2M/E7E7E7E7E7
    mocap_type: optitrack       # any motioncapture backend: optitrack, vicon, qualisys, vrpn, ...
    mocap_hostname: localhost
    rigid_body: cf              # the vehicle's rigid-body name in the motion-capture system
    mocap_options: {}           # extra motioncapture.connect options
    frame_offset: [0.0, 0.0, 0.0]   # [m] world = mocap + offset (the scene's origin in the mocap frame, negated)
    controller: mellinger       # stabilizer.controller: pid | mellinger | indi | brescianini | lee
    estimator: kalman
    tracking_timeout_s: 0.3     # [s] no motion-capture frame for this long: land
    low_battery_v: 3.2          # [V] pm.vbat below this for 0.5 s: land
    takeoff_height_m: 0.5
    takeoff_duration_s: 2.0
    land_duration_s: 2.0
    goto_speed_mps: 0.3         # [m/s] from the take-off point to the plan's start
    mocap_timeout_s: 5.0
    connect_timeout_s: 10.0
    estimator_timeout_s: 10.0
    arm_wait_s: 1.0
    trajectory_id: 1
    dry_run: false              # check and list everything, never open the radio
    dry_run_mocap: false        # in a dry run, also check the motion capture
