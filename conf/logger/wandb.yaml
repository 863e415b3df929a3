# Offline by default: runs land in <run dir>/wandb; upload later with `wandb sync <dir>`.
# Set logger.wandb.offline=false to log live (with WANDB_API_KEY in the environment,
# never in a config).
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: windplan-surrogate
  name: ${task_name}
  save_dir: ${paths.output_dir}
  offline: true
  log_model: false
  group: ""
  tags: []
