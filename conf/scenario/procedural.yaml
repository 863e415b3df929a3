# A procedurally generated tunnel-scale scene (windplan.geometry.procedural): a seeded layout of one
# family on the 5 m x 3 m x 3 m tunnel grid, e.g.
#   python scene.py scenario=procedural scenario.family=courtyards scenario.seed=1000
#   python simulate.py scenario=procedural scenario.family=towers scenario.seed=3 speed=5
kind: procedural
family: towers        # blocks | staggered | towers | canyons | courtyards | cylinders | mixed
seed: 0
scale: tunnel         # tunnel (0.125 m, 40 x 24 x 24) | city (4 m, 64 x 64 x 32)
name: ${scenario.family}-${scenario.scale}-s${scenario.seed}
dx: 0.125             # [m]: the scale's spacing (procedural scenes are built on their scale's grid)
wind_from_deg: 270
speed: 5.0
checkpoint: ${paths.data_dir}/models/surrogate_tunnel.pt   # tunnel scale; at city scale pass checkpoint=<4 m model>
checkpoint_train: python train.py experiment=tunnel
# The tunnel corridor of scenario 1: 0.5 m clear of the walls and the fans, 0.3 m above the floor.
corridor:
  lo: [0.5, 0.5, 0.3]
  hi: [3.5, 2.5, 2.6]
start: null           # no default mission: the buildings differ per seed (give start=[x,y,z] goal=[x,y,z])
goal: null
inflow:
  z0: 0.002             # [m] roughness length
  z_ref: 1.0            # [m] height where the profile equals `speed`
  turbulence: tunnel    # synthetic inlet turbulence (windplan.cfd.turbulence.PRESETS; null = the paper's laminar inlet)
proximity_sigma_m: 0.15   # [m] width of the challenge's obstacle-proximity kernel
clearance_m: 0.1          # [m] vehicle radius with prop guards plus a margin
v_max: 0.5                # [m/s] a Crazyflie in the tunnel
a_max: 1.0                # [m/s^2]
poly4d_error_m: 0.02      # [m] Crazyflie Poly4D pieces within 2 cm of the trajectory
