# Wind-aware flight plans:
#   python plan.py                                   # scenario 1: shipped surrogate and the naive baseline
#   python plan.py source=cfd start=[0.7,2.0,0.8] goal=[3.3,1.0,0.8]
#   python plan.py compare=true                      # surrogate, CFD and naive, judged on the CFD field
#   python plan.py scenario=scenario2 challenge.w2=3 # the paper's re-weighting
defaults:
  - _self_
  - paths: default
  - hydra: default
  - scenario: scenario1
  - challenge: paper
  - vehicle: crazyflie_brushless
  - planner: default

task_name: plan
run_name: ${task_name}/${scenario.name}   # outputs/plan/<scenario>/<time>

source: null            # surrogate | cfd | naive; null = surrogate and naive (the shipped default)
compare: false          # all three sources
start: ${scenario.start}
goal: ${scenario.goal}
speed: ${scenario.speed}                  # [m/s]
wind_from_deg: ${scenario.wind_from_deg}  # [deg], meteorological
checkpoint: ${paths.data_dir}/models/surrogate_cpu_small.pt   # see the model card in README.md
# The CFD wind of the scene (a flow shard from simulate.py); plans are judged on it when present.
cfd_flow: ${paths.data_dir}/flows/${scenario.name}.h5
judge_on_cfd: true
