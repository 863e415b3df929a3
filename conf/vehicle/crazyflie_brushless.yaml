# rotorpy's Crazyflie 2.1 Brushless (rotorpy.vehicles.crazyfliebrushless_params), rotorpy's SE3Control position
# gains and the simulator's position integral (windplan.flight.sim.DEFAULT_KI): what backend=sim flies.
# windplan.challenge.VehicleModel; tests/challenge/test_vehicle.py checks these against rotorpy and the simulator.
name: crazyflie_brushless
mass_kg: 0.044
num_rotors: 4
thrust_coefficient: 4.052e-08   # k_eta [N/(rad/s)^2]
rotor_drag: 5.09e-06            # k_d [kg/rad]: in-plane rotor drag (H force) per rad/s and m/s of airspeed
inflow_drag: 1.19e-05           # k_z [kg/rad]: the same along the rotor axis
translational_lift: 1.11e-03    # k_h [kg/m]: extra thrust per (m/s)^2 of horizontal airspeed, per rotor
kp: [6.5, 6.5, 15.0]            # [1/s^2] position gains (x, y, z)
kd: [4.0, 4.0, 9.0]             # [1/s]
ki: [4.0, 4.0, 8.0]             # [1/s^3] position integral
radius_m: 0.08                  # [m] prop guards: arm 0.043 + propeller 0.0275 + guard
foot_m: 0.03                    # [m] lowest point below the rotor plane
