# One-step tanh MLP 10-30-30-4 on [xF, xL, uL] -> xF' (predicting the change xF' - xF), trained on
# all transitions with Adam, batches of 4096 transitions, cosine-annealed learning rate.
defaults:
  - nn_schema
  - _self_
name: nn
hidden: [30, 30]
activation: tanh        # smooth, for the planner's Newton-type solver (ReLU stalls it)
residual: true
standardize: true
dtype: float32
optim:
  optimizer: adam
  lr: 1.0e-2
  epochs: 40
  batch_size: 4096
  schedule: cosine
  final_lr: 0.01
  eval_every: 5
