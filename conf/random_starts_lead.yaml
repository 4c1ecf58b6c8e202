# Stage `random_starts_lead`: the random-start study (conf/random_starts.yaml: the same 100 hard
# start pairs, all five planners, the model-seed spread) with our lead planner
# (conf/leader/lead.yaml) in place of the paper's leader problem, and its no-model baseline
# (conf/planner/no_model.yaml: one fixed lead policy, no follower model).
defaults:
  - random_starts
  - planner@planners.no_model: no_model
  - override leader: lead
  - _self_
name: random_starts_lead
out: runs/random_starts_lead
