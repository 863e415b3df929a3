# The paper's flight challenge (windplan.challenge.flight_challenge), its Eq. 1:
#   F = w1 (w2 G + k)^2 + w3 D + w4 D (w2 G + k) + w0   (G, k min-max normalised over the fluid cells)
# The flow-naive baseline uses these with w1 = w4 = 0. The paper's re-weighting: challenge.w2=3.
name: paper
w0: 1.0
w1: 1.0
w2: 1.0
w3: 2.0
w4: 1.0
sigma_m: ${scenario.proximity_sigma_m}   # [m] width of the Gaussian proximity kernel
# No-fly zone: fluid cells above this quantile of the most conservative (largest) paper challenge field.
no_fly_quantile: 0.95
