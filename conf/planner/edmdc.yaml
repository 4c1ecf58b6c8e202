# Learned-model planner (paper eq. 10) with the edmdc model at model.path.
defaults:
  - /planner_base/learned@_here_
  - _self_
name: edmdc
learner: edmdc
