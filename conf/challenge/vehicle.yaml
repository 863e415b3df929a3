# The vehicle-aware challenge (windplan.challenge.vehicle): the tracking error [m s] a wind field will cost the
# vehicle of conf/vehicle -- the changes of the mean wind along the path (a per-edge term the exact planner adds),
# gusts through its position loop, closeness to buildings, and each second of flight -- with its few coefficients
# calibrated on simulated flights (`python bench/flight_study.py calibrate`, stored per vehicle).
name: vehicle
calibration: ${paths.data_dir}/calibration/${vehicle.name}.json
compensate_wind: true   # command the curve that cancels the tracking error the predicted wind causes (windplan.planning.compensation)
compensation_model: rollout   # rollout: the nominal vehicle flown in the predicted wind; linear: the linear loop
coefficients: {}   # overrides of the calibrated ones, e.g. challenge.coefficients.time_weight_m=0.1
# The paper's weights: the flow-naive plan (w1 = w4 = 0), the no-fly map and fly.py's accumulated-challenge score.
paper:
  w0: 1.0
  w1: 1.0
  w2: 1.0
  w3: 2.0
  w4: 1.0
  sigma_m: ${scenario.proximity_sigma_m}
no_fly_quantile: 0.95
