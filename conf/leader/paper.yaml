# The leader's horizon problem (paper, Sec. V-A):
#   sum_t u_t^T R u_t + sum_{t=1..T} ||pL_t - pF_t||^2_Q1 + ||pL_t - target||^2_Q2
name: paper                     # labels the runs (runs/guide/<planner>/<name>/...)
problem: horizon                # the paper's horizon NLP; `lead` in leader/lead.yaml
horizon: 5                      # T
q_follower: [2.0, 2.0]          # Q1 diagonal
r: [2.0, 1.0]                   # R diagonal (v, w)
q_target_near: [1.0, 1.0]       # Q2 when the leader-follower distance <= switch_distance
q_target_far: [0.1, 0.1]        # Q2 otherwise: go back to the follower
switch_distance: 1.0            # lambda
stand_in_order: 16              # p-norm order of the smooth obstacle stand-in (even)
safety_margin: 0.001            # extra clearance kept on the stand-in and the box
target_cost: euclidean          # the paper's ||pL_t - target||^2_Q2; `geodesic` in leader/geodesic.yaml
field_spacing: 0.1              # grid of the geodesic distance field (unused by `euclidean`)
