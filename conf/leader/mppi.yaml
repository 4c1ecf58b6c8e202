# The peer of our lead planner: MPPI from pytorch-mppi (src/stackguide/control/mppi.py) on the
# lead planner's prediction, score, horizon and safety checks (leader.lead, from lead.yaml), so
# the two differ in their search alone. Its budget per step is set by samples (K).
defaults:
  - lead
  - _self_
name: mppi
problem: mppi
mppi:
  samples: 256      # K sampled control sequences per step (each a rollout of the lead horizon):
                    # ~5 ms a step (benchmarks/bench_mppi_budget.py)
  temperature: 0.001  # lambda, in the score's units (m of his geodesic distance); with the noise,
                      # chosen on the tuning sets (docs/decisions.md, "The MPPI peer")
  noise_v: 1.5      # m/s: standard deviation of the speed noise
  noise_w: 1.5      # rad/s: of the turn-rate noise
  seed: 0           # of the noise (reset every run)
