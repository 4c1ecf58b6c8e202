# Stage `robustness`: Koopman and the model-based baseline when the true follower is not the
# one the leader modelled: his weights Q1, Q2, Q3, R each scaled by a factor ~ U[0.7, 1.3] per
# start, or his position observed with Gaussian noise; the leader keeps the nominal models. The
# draws are paired: every planner meets the same follower and noise seed on the same start.
defaults:
  - study_base
  - planner@planners.koopman: koopman
  - planner@planners.model_based: model_based
  - _self_
name: robustness
# FATROP (the baseline's solver elsewhere) never returned from some horizon problems of the
# perturbed and noisy runs (docs/results.md); here the baseline uses IPOPT, which has a
# wall-time limit per solve, with FATROP as the retry never needed
planners:
  model_based:
    solver: {name: ipopt, fallback: ""}
starts: {count: 50}
conditions:
  - {name: nominal}            # the same 50 starts with the nominal follower, for comparison
  - {name: weights, weight_range: [0.7, 1.3]}
  - {name: noise_0.02, noise: 0.02}
  - {name: noise_0.05, noise: 0.05}
out: runs/robustness
