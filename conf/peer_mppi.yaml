# Stage `peer_mppi` (one cell per time budget and start set, dvc.yaml): the MPPI peer
# (conf/leader/mppi.yaml: pytorch-mppi on the lead planner's prediction, score and safety
# checks) with the Koopman model and the exact follower, from the lead studies' start sets
# (the same seed and count: runs/random_starts_lead*, whose lead rows it is set beside).
# leader.mppi.samples sets its budget; params.yaml (peer.cells) names each cell's samples.
defaults:
  - study_base
  - planner@planners.koopman: koopman
  - planner@planners.model_based: model_based
  - override leader: mppi
  - _self_
name: peer_mppi
spread: {seeds: [], starts: 0}
conditions:
  - {name: nominal}
out: runs/peer_mppi
