# Stage `random_starts_geodesic`: the random-start study's starts, models and settings with the
# geodesic target cost (conf/leader/geodesic.yaml), for Koopman and the model-based baseline.
defaults:
  - random_starts_schema
  - common
  - world: paper
  - follower: paper
  - leader: geodesic
  - planner@planners.koopman: koopman
  - planner@planners.model_based: model_based
  - _self_
name: random_starts_geodesic
starts: {kind: hard, count: 100, seed: 0, leader_radius: 2.0, min_goal_distance: 2.0}
conditions:
  - {name: nominal}
models: {dir: models, n: 10000, seed: 0}
guidance: {max_steps: 150, reach_radius: 0.5}
seed: 0
workers: 2
out: runs/random_starts_geodesic
