# @package _global_
# python train.py hparams_search=optuna experiment=smoke
# Set hydra.sweeper.storage=sqlite:///${paths.log_dir}/optuna.db to share or resume a study
# (needs sqlalchemy<2 with optuna 2.10).
defaults:
  - override /hydra/sweeper: optuna

optimized_metric: val/nl2
test_after_fit: false

hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null
    study_name: surrogate
    n_jobs: 1
    direction: minimize
    n_trials: 20
    # One diverged trial should not end the study.
    max_failure_rate: 0.25
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 1234
      n_startup_trials: 5
    params:
      model.lr: tag(log, interval(1e-5, 1e-3))
      model.width: choice(8, 10, 12)
      model.weight_decay: tag(log, interval(1e-4, 1e-1))
