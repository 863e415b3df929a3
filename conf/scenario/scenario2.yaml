# The paper's scenario 2: a staggered grid of identical circular cylinders (0.3 m x 1.5 m).
# Dimensions and the reasons for them: windplan.geometry.windtunnel.
kind: windtunnel
name: scenario2
dx: 0.125             # [m]: 40 x 24 x 24 cells (see windtunnel.PLANNING_DX)
wind_from_deg: 270
speed: 5.0
checkpoint: ${paths.data_dir}/models/surrogate_tunnel.pt   # the 0.125 m wind-tunnel surrogate (model card in docs/surrogate.md)
checkpoint_train: python train.py experiment=tunnel
# Along the outermost edge of the cylinders: the box holds the outer half of the y = 2.1 m
# row and the whole y = 2.4 m row, below the cylinder tops, so a path must thread their wakes.
corridor:
  lo: [0.5, 2.0, 0.3]
  hi: [3.5, 2.8, 1.2]
start: [0.6, 2.4, 0.8]
goal: [3.4, 2.4, 0.8]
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
