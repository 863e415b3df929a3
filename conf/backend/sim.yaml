# A rotorpy multirotor through the CFD wind (windplan.flight.sim.SimBackend), e.g. backend.turbulence=false.
# fly.py adds the wind the plans meet (fields, buildings, grid) and the vehicle the plans were made for (their
# provenance's, else the Crazyflie 2.1 Brushless): _partial_.
_target_: windplan.flight.sim.SimBackend
_partial_: true
_convert_: all
sim_rate_hz: 500.0          # [Hz] integration rate: rotorpy's 100 Hz default chatters, 500 Hz and 1 kHz agree
turbulence: true            # seeded OU gusts of variance (2/3) k per component; false: the mean field only
length_scale_m: null        # [m] fixed gust length scale; null: mixing length kappa * distance to floor/buildings
max_length_scale_m: null    # [m] cap on that mixing length; null: the backend's default
perturbation: null          # {mass: 1.1, drag: 0.7}: the flown body's mass and drag times these, its controller nominal
vehicle_radius_m: null      # [m] prop-guard radius for contacts; null: the vehicle's radius_m
foot_m: null                # [m] lowest point below the rotor plane; null: the vehicle's foot_m
position_ki: null           # [1/s^3] position integral gain (x, y, z); 0 turns it off; null: the vehicle's ki
integral_limit_m_s2: null   # [m/s^2] anti-windup clamp of the integral's acceleration; null: the vehicle's
settle_s: 2.0               # [s] hover at the start in the wind before the trajectory starts
landing_speed_m_s: 0.3      # [m/s] fail-safe descent speed
tracking_lost_at_s: null    # [s] fault injection: tracking lost at this time, the vehicle lands
engine: rotorpy              # rotorpy (the reference) | compiled: the same equations compiled with numba, ~10x faster
log_rate_hz: ${log_rate_hz}
geofence_margin_m: ${geofence_margin_m}
