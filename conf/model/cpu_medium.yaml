# 1.8 M parameters at width 16: cpu_small's shape with twice the channels per level. On this CPU a
# training step at 40 x 24 x 24 (batch 4) costs about 1.4 times cpu_small's (small convolutions are
# overhead-bound), for four times the parameters.
defaults:
  - cpu_small
  - _self_
width: 16
