# Stage `no_guidance`: the follower alone, his cost without the leader's terms (distance to her,
# heading alignment), from the same random starts as `random_starts`: the paper's premise is
# that without guidance he does not reach the destination.
defaults:
  - study_base
  - _self_
name: no_guidance
conditions:
  - {name: alone, alone: true}
workers: 1
out: runs/no_guidance
