# The vehicle-aware challenge (conf/challenge/vehicle.yaml) for the scenario's own vehicle (scenario.vehicle: the
# Crazyflie 2.1 Brushless in the tunnel, the 1 kg PX4 SIH quad-X over a city) where a calibration of it holds at the
# scenario's scale (data/calibration/<vehicle>.json); elsewhere the paper's Eq. 1, and a log line says why.
defaults:
  - vehicle
  - _self_
name: auto
calibration: ${paths.data_dir}/calibration/${oc.select:scenario.vehicle,none}.json
