# Stage `evaluate`: python stages/evaluate.py [data.path=...] [models=...] [out=...]
defaults:
  - evaluate_schema
  - common
  - _self_
data:
  path: data/interactions.npz
models: models
learners: [koopman, nn, dmd, edmdc]
horizon: 30              # open-loop prediction steps over the whole held-out test set
paper_trajectories: 20   # Fig. 3a: 10-step predictions of the first 20 test trajectories
paper_horizon: 10
single_trajectory: 0     # Fig. 3b: step-wise errors along this test trajectory
out: metrics
