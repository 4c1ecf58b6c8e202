# The true follower's cost (unknown to the leader):
# ||p' - pL'||^2_Q1 + ||p' - target||^2_Q2 + Q3 <dL', d'> + u^T R u
q_leader: [10.0, 10.0]   # Q1 diagonal
q_target: [0.1, 0.1]     # Q2 diagonal
q_align: -1.0            # Q3
r: [2.0, 0.05]           # R diagonal (v, w)
