# What the learned-model planners (paper eq. 10) share; conf/planner/<learner>.yaml extends it
# with its name and learner, and the NN planner also with its own solver.
kind: learned
solver:
  name: sqp_qpoases     # chosen by benchmarks/bench_planners.py (docs/results.md)
  jit: true
  max_iter: 100
  tol: 1.0e-6
  fallback: ipopt       # retries a failed solve from the same warm start (not jitted)
