# Deep Koopman, our fast preset (docs/architecture.md "Learners"; measured in docs/results.md):
# h = MLP 4-40-40-10 on the standardised state, A and B from least squares on the lifted
# one-step residual given the initial h, then full-batch L-BFGS on the state-space rollout
# loss: windows from s = 0, 10, 20 run to the end of the trajectory (30, 20, 10 steps),
# discounted by gamma = 0.9. One epoch is one L-BFGS step of up to 20 iterations.
defaults:
  - koopman_schema
  - _self_
name: koopman
hidden: [40, 40]
lift_dim: 10
loss: rollout
gamma: 0.9
horizon: 30
stride: 10
init: lstsq
standardize: true
dtype: float32
optim:
  optimizer: lbfgs
  lr: 1.0
  epochs: 15
  batch_size: 0
  schedule: constant
  eval_every: 5
