# @package _global_
# A couple of steps of everything: python train.py debug=fast
trainer:
  max_epochs: 1
  limit_train_batches: 2
  limit_val_batches: 1
  limit_test_batches: 1
  num_sanity_val_steps: 0
  log_every_n_steps: 1
  enable_model_summary: false
callbacks:
  progress_bar:
    refresh_rate: 0
