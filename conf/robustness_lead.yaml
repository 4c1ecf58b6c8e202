# Stage `robustness_lead`: the robustness study (conf/robustness.yaml: the same starts,
# conditions and paired draws, Koopman and the model-based baseline) with our lead planner,
# and its no-model baseline (conf/planner/no_model.yaml), which sees the same noisy
# observations and meets the same perturbed followers.
defaults:
  - robustness
  - planner@planners.no_model: no_model
  - override leader: lead
  - _self_
name: robustness_lead
out: runs/robustness_lead
