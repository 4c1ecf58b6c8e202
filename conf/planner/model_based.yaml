# Model-based baseline (paper eq. 5): the follower's stationarity + log barrier.
name: model_based
kind: model_based
learner: ""
solver:
  name: fatrop          # chosen by benchmarks/bench_planners.py (docs/results.md)
  jit: true
  max_iter: 100
  tol: 1.0e-6
  fallback: ipopt       # retries a failed solve from the same warm start (not jitted)
barrier:
  mu: 1.0               # -mu * sum log(g): the paper's 1/mu (the same at 1)
  relax: 0.01           # the logarithm is replaced by its quadratic extension below g = relax
  stand_in_order: 16    # inner p-norm stand-in of the rectangle and the diamond
