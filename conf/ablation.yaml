# Stage `ablation`: koopman (fast preset) vs koopman_paper (the authors' protocol)
defaults:
  - ablation_schema
  - common
  - _self_
models: models
learners: [koopman, koopman_paper]
n: 10000
seeds: [0, 1, 2]
out: metrics
