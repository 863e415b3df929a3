# Search, shortcutting, trajectory and Crazyflie pieces (windplan.planning.plan_flight).
clearance_m: ${scenario.clearance_m}   # [m] kept from buildings and the floor
v_max: ${oc.select:scenario.v_max,0.5}   # [m/s], the scenario's vehicle
a_max: ${oc.select:scenario.a_max,1.0}   # [m/s^2]
shortcut_tol: 0.05      # largest relative cost increase allowed by line-of-sight shortcutting
poly4d_error_m: ${scenario.poly4d_error_m}   # [m] tolerance of the Crazyflie Poly4D pieces; null skips them
