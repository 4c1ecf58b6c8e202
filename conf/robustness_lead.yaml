# Stage `robustness_lead`: the robustness study (conf/robustness.yaml: the same starts,
# conditions and paired draws, Koopman and the model-based baseline) with our lead planner.
defaults:
  - robustness
  - override leader: lead
  - _self_
name: robustness_lead
out: runs/robustness_lead
