# The flight study's protocol (bench/flight_study.py, windplan.study): which scenes and seeds each part of the
# work may use, written down before measuring. A set's role says what it is for:
#   calibration  fits the vehicle challenge's coefficients (bench/flight_study.py calibrate --set <name>);
#   development  chooses between methods (the compensation model, the challenge's terms): studied as often as needed;
#   test         drawn once and measured once, at the end (bench/flight_study.py study --set test): its scenes,
#                missions and seed are fixed here, a calibration on it is refused, and a study of its scenes runs
#                only as the whole set.
# Procedural scenes are <family>-tunnel-s<seed>; map tiles <extract>@<x>,<y>@<wind from [deg]>, the dataset's
# 120 m geometry id (data/osm/<extract>.osm.pbf, UTM centre) at one wind direction, on 64 x 64 x 32 cells at 4 m.
sets:
  calibration:      # training families of the surrogate (dataset-v2 and v3 hold seeds 0-79), seeds nothing else uses
    role: calibration
    scenes: [blocks-tunnel-s2000, towers-tunnel-s2000, canyons-tunnel-s2000, cylinders-tunnel-s2000,
             mixed-tunnel-s2000]
    missions: 12
    seed: 0
    # the candidates (every combination; the other coefficients from `base`, windplan.challenge.VehicleCoefficients)
    grid: {wind_change: [0.0, 0.3, 1.0], time_weight_m: [0.01, 0.03], contact_weight_m_s: [0.05, 0.2]}
    base: {smoothing: 0.25}
  development:      # the paper's two scenarios and the two held-out-family scenes the previous study iterated on
    role: development
    scenes: [scenario1, scenario2, courtyards-tunnel-s1000, staggered-tunnel-s1000]
    missions: 40
    seed: 0
  test:             # drawn on 21 December 2026: the families held out of the surrogate, layout seeds never used
    role: test
    scenes: [courtyards-tunnel-s3000, courtyards-tunnel-s3001, staggered-tunnel-s3000, staggered-tunnel-s3001]
    missions: 40
    seed: 3000
  city_calibration: # training tiles of the city surrogate (not inside the default 500 m plan tiles)
    role: calibration
    vehicle: px4_sihsim_quadx
    scenes: ["helsinki_centre@386124,6672241@270", "kotka@498036,6709779@270"]
    missions: 12
    seed: 0
    # city scale: a second of flight and a metre of error weigh as in the tunnel relative to the vehicle's own
    # scale (its tracking errors are decimetres to metres, its contact width a metre)
    grid: {wind_change: [0.0, 0.3, 1.0], time_weight_m: [0.1, 0.3], contact_weight_m_s: [0.5, 2.0]}
    base: {smoothing: 0.25, contact_width_m: 1.0}
  city_test:        # held-out tiles of both extracts (inside the default plan tiles, held out of the city surrogate)
    role: test
    vehicle: px4_sihsim_quadx
    scenes: ["helsinki_centre@386124,6672001@270", "helsinki_centre@386124,6672001@225",
             "helsinki_centre@386004,6671641@270", "helsinki_centre@386004,6671641@225",
             "kotka@496956,6711339@270", "kotka@496956,6711339@225"]
    missions: 20
    seed: 3000
    # and the QGC / WPL export of the vehicle-aware path (straight segments, no compensation)
    plans: [naive, naive_compensated, vehicle_cfd_path, vehicle_cfd, vehicle_surrogate, vehicle_cfd_mission]
# The robustness study: the same plans flown with the simulated body's mass and drag off the planner's model
# (bench/flight_study.py study --perturb); the planner keeps its nominal vehicle.
perturbations: ["mass=0.9", "mass=1.1", "drag=0.7", "drag=1.3"]
# The CFD wind of a study scene (bench/flight_study.py flows): simulate.py converged as dataset-v3's samples are.
flows:
  tunnel: ["schedule.flow_throughs=[60,1,0.02]", "schedule.converge={targets:{u:0.01,k:0.1}}"]
  city: ["schedule.flow_throughs=[40,1,0.02]", "schedule.converge={targets:{u:0.03,k:0.1}}"]
# Map tiles: the scenario entry of each extract and the tile's grid (the dataset-v3 city samples'), at 3 m/s at 10 m
# (about 5 m/s at 100 m): the 1 kg SIH quad-X (SIH_KDV = 1 N/(m/s)) leans 45 degrees against 9 m/s, and the
# scenarios' 5 m/s at 10 m blows 8 m/s aloft, beyond what it holds in gusts (measured: docs/flight_challenge.md).
tiles:
  extracts: {helsinki_centre: helsinki, kotka: kotka}
  footprint: 120.0
  shape: [64, 64, 32]
  speed: 3.0
