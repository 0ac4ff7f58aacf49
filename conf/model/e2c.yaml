# E2C (Watter et al. 2015), the paper's baseline (baselines/e2c.py).
name: e2c
params:
  kl_lambda: 0.25              # weight of the transition-consistency KL
