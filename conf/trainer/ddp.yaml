# Data-parallel over every GPU of every node: python train.py trainer=ddp trainer.num_nodes=2
# On CPU (the tests): trainer=ddp trainer.accelerator=cpu trainer.devices=2 (gloo backend).
_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
max_epochs: 128
accelerator: gpu
devices: -1          # all GPUs of the node
strategy: ddp
num_nodes: 1         # Lightning's default, listed so that it can be overridden for multi-node runs
