# Stage `calibrate`: split-conformal bounds of a learned model's k-step position errors, k = 1..H
# (H = the lead planner's horizon), from closed-loop runs of the lead planner with that model
# (stackguide.analysis.conformal).
#   python stages/calibrate.py planner=<koopman|nn|dmd|edmdc> model.path=<model folder> out=<dir>
# The planner must be the model's learner (conf/planner/<learner>.yaml). Both start sets use
# seeds disjoint from every reported and tuning set (0-5 and 11), half hard, half paper-like.
defaults:
  - calibrate_schema
  - common
  - world: paper
  - follower: paper        # the TRUE follower
  - leader: lead           # our lead planner; H = leader.lead.horizon
  - planner: koopman
  - _self_

model:
  path: models/${planner.learner}/n10000/s0
delta: 0.05                # the radii bound each k-step error with probability 1 - delta
calibration: {seed: 1001, runs: 100}   # the radii come from every window of these runs
coverage: {seed: 1002, runs: 100}      # held-out runs: the empirical coverage per k
starts:                    # as the studies' start sets (conf/study_base.yaml, paper-like kind)
  leader_radius: 2.0
  min_goal_distance: 2.0
  leader_distance: [0.6, 1.1]
  heading_offset_deg: 65.0
guidance:
  max_steps: 150
  reach_radius: 0.5
workers: 2                 # processes the closed loops run on
out: runs/calibrate/${planner.name}
