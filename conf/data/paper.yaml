# Interactive trajectories as in the paper: N = 10000 of length S = 30.
n: 10000
length: 30
seed: 0
out: data/interactions.npz
follower_start_half_width: 2.0   # follower starts in the 4 x 4 square around the leader's start
leader:
  goal_fraction: 0.5             # share of goal-directed leaders; the rest drive random controls
  lookahead: 0.4
  n_directions: 36
  turn_gain: 0.8
  heading_noise: 0.2             # radians
  speed_range: [0.6, 2.0]        # cruise speed of a goal-directed leader, drawn per trajectory
  field_spacing: 0.05            # grid of the distance-to-target field
  field_clearance: 0.15          # grid nodes closer than this to an obstacle are blocked
