# rotorpy's Crazyflie 2.0 (rotorpy.vehicles.crazyflie_params: Foerster 2015's identification, no translational
# lift) with the same position gains and integral as the Brushless. The simulator flies the Brushless only, so
# no calibration ships for this one (`python bench/flight_study.py calibrate --vehicle crazyflie_2` refuses: it needs a
# simulator of it first). tests/challenge/test_vehicle.py checks these numbers against rotorpy.
name: crazyflie_2
mass_kg: 0.03
num_rotors: 4
thrust_coefficient: 2.3e-08
rotor_drag: 1.02506e-06
inflow_drag: 7.553e-07
translational_lift: 0.0
kp: [6.5, 6.5, 15.0]
kd: [4.0, 4.0, 9.0]
ki: [4.0, 4.0, 8.0]
radius_m: 0.067                 # [m] arm 0.043 + 45 mm propeller radius 0.0235, no guards (our estimate)
foot_m: 0.02                    # [m] our estimate
