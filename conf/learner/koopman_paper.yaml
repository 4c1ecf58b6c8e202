# The authors' Koopman protocol (paper-facts.md, "Learners"): h = MLP 4-40-40-10 on the raw
# state, the lifted one-step loss with every y_k from the true state, gamma = 0.9 over the 30
# transitions, A and B from U[0, 1), SGD lr 1e-4 momentum 0.6, batch 64 trajectories,
# 1000 epochs. The squared residual is averaged over the 14 lifted coordinates: summed, SGD at
# lr 1e-4 diverges in the first epoch on our data (docs/results.md).
defaults:
  - koopman_schema
  - _self_
name: koopman_paper
hidden: [40, 40]
lift_dim: 10
loss: lifted
coord_mean: true
gamma: 0.9
init: uniform
standardize: false
dtype: float32
optim:
  optimizer: sgd
  lr: 1.0e-4
  momentum: 0.6
  epochs: 1000
  batch_size: 64
  schedule: constant
  eval_every: 10      # held-out loss and h's scale every 10 epochs (and after the last): every
                      # epoch cost 0.29 of its 0.84 s on one thread (the model is the same)
