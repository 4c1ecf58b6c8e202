# The peer of our lead planner: MPPI from pytorch-mppi (src/stackguide/control/mppi.py) on the
# lead planner's prediction, score, horizon and safety checks (leader.lead, from lead.yaml), so
# the two differ in their search alone. Its budget per step is set by samples (K).
defaults:
  - lead
  - _self_
name: mppi
problem: mppi
mppi:
  samples: 64       # K sampled control sequences per step (each a rollout of the lead horizon)
  temperature: 0.1  # lambda, in the score's units (m of his geodesic distance)
  noise_v: 0.8      # m/s: standard deviation of the speed noise
  noise_w: 1.0      # rad/s: of the turn-rate noise
  seed: 0           # of the noise (reset every run)
