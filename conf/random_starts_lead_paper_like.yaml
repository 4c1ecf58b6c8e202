# Stage `random_starts_lead_paper_like`: the lead planner from starts drawn like the paper's
# (starts.kind: paper_like: the leader 0.6-1.1 from the follower, her heading within 65 degrees
# of her bearing to the destination), every planner (the no-model baseline included, from
# conf/random_starts_lead.yaml), no model-seed spread.
defaults:
  - random_starts_lead
  - _self_
name: random_starts_lead_paper_like
starts: {kind: paper_like}
spread: {seeds: [], starts: 0}
out: runs/random_starts_lead_paper_like
