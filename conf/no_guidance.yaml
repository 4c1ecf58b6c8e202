# Stage `no_guidance`: the follower alone, his cost without the leader's terms (distance to her,
# heading alignment), from the same random starts as `random_starts`: the paper's premise is
# that without guidance he does not reach the destination.
defaults:
  - no_guidance_schema
  - common
  - world: paper
  - follower: paper
  - leader: paper
  - _self_
name: no_guidance
starts: {kind: hard, count: 100, seed: 0, leader_radius: 2.0, min_goal_distance: 2.0}
conditions:
  - {name: alone, alone: true}
guidance: {max_steps: 150, reach_radius: 0.5}
seed: 0
workers: 1
out: runs/no_guidance
