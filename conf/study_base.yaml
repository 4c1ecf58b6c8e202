# What every study shares (stages/study.py --config-name <study>: random_starts,
# random_starts_geodesic, random_starts_lead, random_starts_lead_paper_like, no_guidance,
# robustness, robustness_lead): the paper's world, follower and leader problem, the hard start
# set, the models trained on N = 10000 (seed 0), the closed loop's bounds, two workers.
defaults:
  - study_schema
  - common
  - world: paper
  - follower: paper
  - leader: paper
  - _self_
starts: {kind: hard, count: 100, seed: 0, leader_radius: 2.0, min_goal_distance: 2.0}
models: {dir: models, n: 10000, seed: 0}
guidance: {max_steps: 150, reach_radius: 0.5}
seed: 0
workers: 2
