# Stage `multi_follower`: one leader guides a group of k followers home (conf/planner/herding.yaml
# and the group lead planner, control.group_lead). For each k its own start sets
# (starts.kind: group, analysis.sampling.sample_group_starts): the leader anywhere free, each
# follower within leader_radius of her, at least min_apart from her and from each other and
# min_goal_distance from the destination, headings uniform. Each follower answers the leader's
# next state and keeps world.separation from every robot along his step, in index order. A run
# has at most guidance.max_steps + guidance.steps_per_follower (k - 1) steps; it succeeds when
# every follower is within reach_radius of the destination at one step with nothing broken
# before. Every run of a k, whatever its planner, starts from the same sets.
defaults:
  - study_base
  - planner@planners.koopman: koopman
  - planner@planners.nn: nn
  - planner@planners.dmd: dmd
  - planner@planners.edmdc: edmdc
  - planner@planners.model_based: model_based
  - planner@planners.no_model: no_model
  - planner@planners.herding: herding
  - override leader: lead
  - _self_
name: multi_follower
starts: {kind: group, count: 100, seed: 0, leader_radius: 2.5, min_apart: 0.5,
         min_goal_distance: 2.0}
conditions:
  - {name: k1, followers: 1}
  - {name: k2, followers: 2}
  - {name: k3, followers: 3}
  - {name: k5, followers: 5}
guidance: {max_steps: 150, reach_radius: 0.5, steps_per_follower: 75}
out: runs/multi_follower
