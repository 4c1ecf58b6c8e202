# Stage `random_starts`: every planner from the same random start pairs (leader within 2 of the
# follower, follower at least 2 from the destination); the learned planners also with the models
# of other seeds on the first starts, to show the spread over training seeds.
# starts.kind=paper_like: the paper-like start set instead (the leader 0.6 to 1.1 from him, her
# heading within 65 degrees of the bearing to the destination; keys leader_distance,
# heading_offset_deg); the hard set (kind: hard) keeps the draws of every earlier result.
defaults:
  - random_starts_schema
  - common
  - world: paper
  - follower: paper
  - leader: paper
  - planner@planners.koopman: koopman
  - planner@planners.nn: nn
  - planner@planners.dmd: dmd
  - planner@planners.edmdc: edmdc
  - planner@planners.model_based: model_based
  - _self_
name: random_starts
starts: {kind: hard, count: 100, seed: 0, leader_radius: 2.0, min_goal_distance: 2.0}
spread: {seeds: [1, 2], starts: 30}
conditions:
  - {name: nominal}
models: {dir: models, n: 10000, seed: 0}
guidance: {max_steps: 150, reach_radius: 0.5}
seed: 0
workers: 2
out: runs/random_starts
