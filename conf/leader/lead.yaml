# Our leader problem (not the paper's): receding-horizon search over closed-loop lead policies,
# rolled out against the planner's follower model (a learned model, or the exact follower for
# model_based) and scored by the FOLLOWER's geodesic distance to the destination
# (src/stackguide/control/lead.py). Of the paper's leader keys only r is used: the control
# cost reported for every run, so runs of all leader problems compare.
defaults:
  - paper
  - _self_
name: lead
problem: lead
lead:
  gaps: [1.0, 1.5, 2.2, 3.0]        # m: how far ahead of him along his shortest path she leads
  offsets: [-0.8, -0.4, 0.0, 0.4, 0.8]  # rad: heading target = his descent direction turned by this
  horizon: 10                       # rollout steps per candidate
  blend: 0.5                        # m: within this of the lead point her aim turns to his direction
  heading_bias: 0.5                 # weight of his direction in the aim while far from the lead point
  speed_gain: 1.5                   # 1/s: v = gain * distance to the lead point (capped, aligned)
  slide_clearance: 0.3              # m: within this of an obstacle her aim slides along it
  slide_push: 0.1                   # outward part added to a slid aim
  path_weight: 0.05                 # score: path_weight * sum_t D(pF_t) + terminal_weight * D(pF_H)
  terminal_weight: 1.0
  clamp: true                       # cut learned predictions at the first obstacle crossing
  cut_weight: 10.0                  # score per metre of those predictions cut off: he presses on
                                    # an obstacle, where he is pinned or cuts its corner
  keep_previous: true               # the last plan, shifted by one step, is one more candidate
  switch_margin: 0.5                # m: another candidate replaces it only if better by this
  field_spacing: 0.1                # m: grid of the distance field
  field_clearance: 0.2              # m: grid nodes this close to an obstacle are blocked
  refine_iterations: 0              # cross-entropy iterations over (gap, offset) after the family
  refine_samples: 20
  refine_elite: 5
  seed: 0                           # of the refinement's samples (reset every run)
