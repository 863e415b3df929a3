# rotorpy's Crazyflie 2.0 (rotorpy.vehicles.crazyflie_params: Foerster 2015's identification, no translational
# lift) with the same position gains and integral as the Brushless. No calibration ships for it (plan.py and the
# study name `python bench/flight_study.py calibrate --vehicle crazyflie_2` to make one).
# tests/challenge/test_vehicle.py checks these numbers against rotorpy.
name: crazyflie_2
mass_kg: 0.03
num_rotors: 4
thrust_coefficient: 2.3e-08
rotor_drag: 1.02506e-06
inflow_drag: 7.553e-07
translational_lift: 0.0
parasitic_drag: [0.0, 0.0, 0.0]
kp: [6.5, 6.5, 15.0]
kd: [4.0, 4.0, 9.0]
ki: [4.0, 4.0, 8.0]
integral_limit_m_s2: [6.0, 6.0, 4.0]
kp_att: 310.0
kd_att: 57.0
radius_m: 0.067                 # [m] arm 0.043 + 45 mm propeller radius 0.0235, no guards (our estimate)
foot_m: 0.02                    # [m] our estimate
inertia_kg_m2: [1.43e-05, 1.43e-05, 2.89e-05]
rotor_positions_m: [[0.030405591590739998, 0.030405591590739998, 0.0], [0.030405591590739998, -0.030405591590739998, 0.0],
                    [-0.030405591590739998, -0.030405591590739998, 0.0], [-0.030405591590739998, 0.030405591590739998, 0.0]]
rotor_directions: [1, -1, 1, -1]
yaw_moment_coefficient: 7.8e-10
flapping_coefficient: 0.0
motor_time_constant_s: 0.072
rotor_speed_min: 0.0
rotor_speed_max: 2500.0
