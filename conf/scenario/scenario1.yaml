# The paper's scenario 1: a tiered 2.2 m tower upstream of a 1.5 m block of stacked boxes.
# Dimensions and the reasons for them: windplan.geometry.windtunnel.
kind: windtunnel
name: scenario1
dx: 0.125             # [m]: 40 x 24 x 24 cells over the 5 m x 3 m x 3 m domain (see PLANNING_DX)
wind_from_deg: 270    # the fan array blows along +x
speed: 5.0            # [m/s], the paper's test speed
checkpoint: ${paths.data_dir}/models/surrogate_tunnel.pt   # the 0.125 m wind-tunnel surrogate (model card in docs/surrogate.md)
checkpoint_train: python train.py experiment=tunnel
# Allowed flight box [m]: 0.5 m clear of the side walls and the fans, 0.3 m above the floor,
# 0.4 m below the ceiling, and ending 0.85 m behind the lower block.
corridor:
  lo: [0.5, 0.5, 0.3]
  hi: [3.5, 2.5, 2.6]
# A straight line between these crosses both obstacles.
start: [0.7, 2.0, 0.8]
goal: [3.3, 1.0, 0.8]
# Inflow log law (Richards & Hoxey) at model scale: smooth false floor, reference at 1 m.
inflow:
  z0: 0.002             # [m] roughness length
  z_ref: 1.0            # [m] height where the profile equals `speed`
  turbulence: tunnel    # synthetic inlet turbulence (windplan.cfd.turbulence.PRESETS; null = the paper's laminar inlet)
proximity_sigma_m: 0.15   # [m] width of the challenge's obstacle-proximity kernel
clearance_m: 0.1          # [m] vehicle radius with prop guards plus a margin
v_max: 0.5                # [m/s] a Crazyflie in the tunnel
a_max: 1.0                # [m/s^2]
poly4d_error_m: 0.02      # [m] Crazyflie Poly4D pieces within 2 cm of the trajectory
