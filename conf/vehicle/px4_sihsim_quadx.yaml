# A 1 kg quad-X aligned with PX4's SIH simulator: rotorpy.vehicles.px4_sihsim_quadx_params (the 10040_sihsim_quadx
# airframe: SIH_MASS, SIH_IXX/IYY/IZZ, SIH_T_MAX / rotor_speed_max^2, SIH_T_TAU) plus SIH's first-order drag, which
# rotorpy's file leaves out: SIH_KDV = 1 N/(m/s) (PX4's default, D = -KDV v: a 5 m/s wind tilts it 27 degrees),
# written as rotor drag k_d = k_z = KDV / (4 omega_hover) so that at hover the four rotors drag KDV per m/s of
# airspeed on every axis. The city-scale vehicle (calibrated on city tiles at 4 m). Position loop: rotorpy
# SE3Control's gains with the simulator's integral, as the Crazyflies, its clamp at 9 m/s^2 horizontally (PX4's
# MPC_TILTMAX_AIR allows 45 degrees, 9.8 m/s^2: the mean drag of a 9 m/s wind); attitude gains rotorpy's defaults.
# tests/challenge/test_vehicle.py checks every number against rotorpy and SIH_KDV.
name: px4_sihsim_quadx
mass_kg: 1.0
num_rotors: 4
thrust_coefficient: 5.0e-06     # k_eta [N/(rad/s)^2]: 5 N per rotor at 1000 rad/s
rotor_drag: 0.0003569607807317661    # [kg/rad] SIH_KDV / (4 omega_hover), omega_hover = 700.36 rad/s
inflow_drag: 0.0003569607807317661
translational_lift: 0.0
parasitic_drag: [0.01, 0.01, 0.01]   # c_D [N/(m/s)^2]: 0.25 N at 5 m/s, 1 N at 10 m/s of airspeed
kp: [6.5, 6.5, 15.0]
kd: [4.0, 4.0, 9.0]
ki: [4.0, 4.0, 8.0]
integral_limit_m_s2: [9.0, 9.0, 4.0]
kp_att: 310.0
kd_att: 57.0
max_tilt_deg: 45.0              # [deg] the position controller's tilt limit, vertical thrust first (PX4's MPC_TILTMAX_AIR)
radius_m: 0.37                  # [m] arm 0.17 sqrt(2) = 0.24 + a 10-inch propeller's radius 0.127 (our estimate)
foot_m: 0.1                     # [m] landing gear below the rotor plane (our estimate)
inertia_kg_m2: [0.025, 0.025, 0.03]
rotor_positions_m: [[0.17, -0.17, 0.0], [-0.17, 0.17, 0.0], [0.17, 0.17, 0.0], [-0.17, -0.17, 0.0]]
rotor_directions: [-1, -1, 1, 1]
yaw_moment_coefficient: 1.0e-07
flapping_coefficient: 0.0
motor_time_constant_s: 0.05
rotor_speed_min: 0.0
rotor_speed_max: 1000.0
