# The paper's size: 9.95e7 parameters (width 36, 6 levels, deepest widths capped at 720).
defaults:
  - cpu_small
width: 36
depth: 6
emb_dim: 128
max_width: 720
plateau_patience: 5
image_every_n_epochs: 5
