# Fly plans and score the flights as the paper does:
#   python plan.py compare=true                            # writes plan_{surrogate,cfd,naive}.json
#   python fly.py plan=<that run dir> backend=sim trials=3  # every plan, 3 simulated trials each
#   python fly.py plan=<plan.json> backend=none             # perfect tracking (a reference)
#   python fly.py plan=<plan.json> backend=cflib backend.options.uri=radio://0/80/2M/E7E7E7E7E7   # a real Crazyflie
# The backend is a config group (conf/backend/{none,sim,cflib}.yaml); its options are e.g.
# backend.turbulence=false (sim) or backend.options.dry_run=true (cflib).
defaults:
  - _self_
  - paths: default
  - hydra: default
  - backend: sim   # none (perfect tracking) | sim (rotorpy in the CFD wind) | cflib (a real Crazyflie)

task_name: fly            # outputs/<task_name>/<time> (conf/hydra/default.yaml)

plan: null        # a plan file from plan.py, or a plan.py run directory (every plan_*.json in it)
trials: 3         # flights per plan; trial i of every plan uses seed + i
seed: 0
workers: 1        # simulated trials in parallel processes (the cflib backend always flies one at a time)
# The CFD wind the flights meet and are scored on; null: the one the plan records, else data/flows/<scenario>.h5.
cfd_flow: null
# Given to every backend:
geofence_margin_m: 0.3   # [m] the fence is the plan's corridor grown by this, clipped to the scene
                         # (windplan.flight.geofence.DEFAULT_MARGIN_M; tests/test_one_rule.py keeps them equal)
log_rate_hz: 100.0       # [Hz] flight-log rate (the cflib backend logs at least 50 Hz)
