# Stage `random_starts`: every planner from the same random start pairs (leader within 2 of the
# follower, follower at least 2 from the destination); the learned planners also with the models
# of other seeds on the first starts, to show the spread over training seeds.
# starts.kind=paper_like: the paper-like start set instead (the leader 0.6 to 1.1 from him, her
# heading within 65 degrees of the bearing to the destination; keys leader_distance,
# heading_offset_deg); the hard set (kind: hard) keeps the draws of every earlier result.
defaults:
  - study_base
  - planner@planners.koopman: koopman
  - planner@planners.nn: nn
  - planner@planners.dmd: dmd
  - planner@planners.edmdc: edmdc
  - planner@planners.model_based: model_based
  - _self_
name: random_starts
spread: {seeds: [1, 2], starts: 30}
conditions:
  - {name: nominal}
out: runs/random_starts
