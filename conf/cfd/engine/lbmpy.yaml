# CPU engine: lbmpy D3Q19 SRT + Smagorinsky LES, fp32, vectorised, OpenMP (pip install -e ".[cfd]").
name: lbmpy
options:
  smagorinsky: 0.2        # the LES constant C, stable at city scale; 0 switches the LES off
  sides: periodic         # or free_slip
  floor: log_law          # the log law's wall model over the inflow's z0, or no_slip (bounce-back, dataset-v2)
  outlet: fixed_density   # or extrapolation
  buffer_cells: null      # sponge before the outlet; null = clip(nx // 8, 4, 32)
  threads: null           # OpenMP threads; null = OMP_NUM_THREADS or min(2, cores)
