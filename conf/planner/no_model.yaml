# The no-model baseline of our lead problem (needs leader=lead): ONE fixed lead policy of the
# lead planner's family (conf/leader/lead.yaml: its field and policy knobs), applied every step
# to the observed follower, no follower model, no rollout, no search (control/lead.py,
# NoModelPlanner). model.path is not used.
name: no_model
kind: no_model
learner: ""
# The law: chosen by benchmarks/tune_no_model.py (every one of the family's 4 x 5 candidates as
# a fixed law, closed on the true follower, on tuning starts only: the hard set with seeds 0, 1
# and 3 and the paper-like set with seed 0, 30 starts each; the most successes, ties by fewer
# median steps): gap 1.0, offset -0.4 reached 107/120 (median 70 steps); next (1.0, 0.0) and
# (1.0, 0.4) with 106/120; the worst law 93/120 (2026-12-22). The seed-0 sets share their
# follower positions with the studies' first 30 starts; on sets disjoint from them
# (--hard-seeds 1,3 --paper-like-seeds 1,3) the same law is first, 110/120.
policy:
  gap: 1.0              # m: how far ahead of him along his shortest path she leads
  offset: -0.4          # rad: her heading target = his descent direction turned by this
