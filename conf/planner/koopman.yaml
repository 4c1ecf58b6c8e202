# Learned-model planner (paper eq. 10) with the koopman model at model.path.
defaults:
  - /planner_base/learned@_here_
  - _self_
name: koopman
learner: koopman
