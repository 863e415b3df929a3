# A real Crazyflie over a Crazyradio, motion capture streamed as external pose
# (windplan.flight.cflib.CflibBackend with its CflibOptions), e.g. backend.options.uri=radio://0/80/2M/E7E7E7E7E7.
# Try backend.options.dry_run=true first.
_target_: windplan.flight.cflib.CflibBackend
options:
  _target_: windplan.flight.cflib.CflibOptions
  _convert_: all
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
  log_rate_hz: ${log_rate_hz}
  geofence_margin_m: ${geofence_margin_m}
