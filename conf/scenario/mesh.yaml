# Any closed mesh (STL / OBJ / PLY), e.g. a wind-tunnel model or a CAD city:
#   python scene.py scenario=mesh scenario.file=/path/to/model.stl scenario.dx=0.05
kind: mesh
name: mesh
file: ???
dx: ???
scale: 1.0            # applied to the mesh coordinates first (0.001 for millimetres)
padding: 0.0          # [m] added around the mesh bounds on the sides and the top
repair: true          # try to close a mesh that is not watertight (with a warning)
wind_from_deg: 270
speed: 5.0
checkpoint: null      # a surrogate trained at this dx: pass checkpoint=<file>
corridor: null
start: null
goal: null
inflow:
  z0: 0.1
  z_ref: 10.0
proximity_sigma_m: 8.0    # [m] width of the challenge's obstacle-proximity kernel
clearance_m: 2.0          # [m] kept from buildings and the floor
v_max: 5.0                # [m/s]
a_max: 2.0                # [m/s^2]
poly4d_error_m: null      # city-scale flights do not fit a Crazyflie's 31 pieces: no Poly4D export
