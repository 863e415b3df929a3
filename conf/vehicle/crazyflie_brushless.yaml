# rotorpy's Crazyflie 2.1 Brushless (rotorpy.vehicles.crazyfliebrushless_params), rotorpy's SE3Control gains and
# the simulator's position integral: the wind-tunnel vehicle (calibrated at tunnel scale, 0.125 m grids).
# windplan.challenge.VehicleModel; tests/challenge/test_vehicle.py checks every number against rotorpy.
name: crazyflie_brushless
mass_kg: 0.044
num_rotors: 4
thrust_coefficient: 4.052e-08   # k_eta [N/(rad/s)^2]
rotor_drag: 5.09e-06            # k_d [kg/rad]: in-plane rotor drag (H force) per rad/s and m/s of airspeed
inflow_drag: 1.19e-05           # k_z [kg/rad]: the same along the rotor axis
translational_lift: 1.11e-03    # k_h [kg/m]: extra thrust per (m/s)^2 of horizontal airspeed, per rotor
parasitic_drag: [0.0, 0.0, 0.0] # c_D [N/(m/s)^2] of the frame, body x, y, z
kp: [6.5, 6.5, 15.0]            # [1/s^2] position gains (x, y, z), rotorpy SE3Control's
kd: [4.0, 4.0, 9.0]             # [1/s]
ki: [4.0, 4.0, 8.0]             # [1/s^3] position integral (windplan.flight.sim.IntegralSE3Control)
integral_limit_m_s2: [6.0, 6.0, 4.0]   # [m/s^2] its anti-windup clamp
kp_att: 3264.54                 # [1/s^2] attitude gains (rotorpy's parameter file)
kd_att: 361.58                  # [1/s]
radius_m: 0.08                  # [m] prop guards: arm 0.043 + propeller 0.0275 + guard
foot_m: 0.03                    # [m] lowest point below the rotor plane
inertia_kg_m2: [3.3e-05, 3.6e-05, 5.9e-05]
rotor_positions_m: [[0.030405591590739998, 0.030405591590739998, 0.0], [0.030405591590739998, -0.030405591590739998, 0.0],
                    [-0.030405591590739998, -0.030405591590739998, 0.0], [-0.030405591590739998, 0.030405591590739998, 0.0]]
rotor_directions: [1, -1, 1, -1]
yaw_moment_coefficient: 7.8e-10 # k_m [N m/(rad/s)^2]
flapping_coefficient: 0.0
motor_time_constant_s: 0.05
rotor_speed_min: 0.0            # [rad/s]
rotor_speed_max: 3100.0
