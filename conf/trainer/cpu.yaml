# Only non-default Trainer arguments live here.
_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: cpu
devices: 1
max_epochs: 128          # the paper's limit; early stopping usually ends sooner
