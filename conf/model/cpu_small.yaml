# 0.46 M parameters at width 8: trains on 2 CPU cores. The task adds `stats` and `dx` from the data.
_target_: windplan.model.module.SurrogateModule
width: 8
depth: 4
emb_dim: 32
max_width: null
max_groups: 8
lr: 1.0e-4
weight_decay: 0.01
plateau_patience: null
image_every_n_epochs: 1
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true
  lr: ${model.lr}
  weight_decay: ${model.weight_decay}
loss_weights: null       # per-channel loss weights [u, v, w, k]; null: equal
loss: mse                # mse (normalised targets) or relative (the per-sample, per-channel nl2 squared)
noise: none              # none, or inverse_variance: weight cells by 1/(1+(se/noise_tau)^2) (shard schema v2)
noise_tau: 0.1           # [normalised target units] the error scale below which target noise stops mattering
unconverged_k: keep      # keep, or mask: k of samples that reached the averaging cap unconverged is not learnt
channels_last: false     # channels_last_3d memory layout in training
