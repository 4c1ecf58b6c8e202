# Stage `random_starts_geodesic`: the random-start study's starts, models and settings with the
# geodesic target cost (conf/leader/geodesic.yaml), for Koopman and the model-based baseline.
defaults:
  - study_base
  - planner@planners.koopman: koopman
  - planner@planners.model_based: model_based
  - override leader: geodesic
  - _self_
name: random_starts_geodesic
conditions:
  - {name: nominal}
out: runs/random_starts_geodesic
