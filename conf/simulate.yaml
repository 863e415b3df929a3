# Lattice-Boltzmann wind over a scene.
#   one sample:  python simulate.py scenario=scenario1 speed=5.0
#   a campaign:  python simulate.py campaign=dataset            (resumable; -m with submitit to scale out)
defaults:
  - _self_
  - paths: default
  - hydra: default
  - cfd/engine: lbmpy
  - scenario: scenario1
  - campaign: null

task_name: simulate            # outputs/<task_name>/<time> (conf/hydra/default.yaml)

speed: ${scenario.speed}                  # [m/s] at the inflow reference height (one-sample mode)
wind_from_deg: ${scenario.wind_from_deg}  # [deg], meteorological
seed: 0
schedule:
  preset: cpu             # paper (3e5 steps, averages every 2,000 from 1.5e5), cpu or test
  flow_throughs: null     # or [total, average_start, average_every] in flow-through times
  # Run until converged instead (needs flow_throughs = [cap, shortest start-up, sample interval]):
  #   'schedule.flow_throughs=[40,1,0.02]' '+schedule.converge={targets:{u:0.01,k:0.1}}'
  # keys: targets (channel -> relative sampling error), min_average and batch [flow-throughs],
  # batches (16), on_unconverged (flag | reject); see windplan.cfd.schedule.Convergence.
  converge: null
flow_dtype: float32       # u, v, w, k in the shard: float32 or float16
progress: true
