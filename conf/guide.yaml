# Stage `guide`: receding-horizon guidance (Algorithm 1) of the true follower.
#   python stages/guide.py planner=<koopman|nn|dmd|edmdc|model_based> start=<A|B|C>
#   any start: start.name=mine start.leader=[x,y,th] start.follower=[x,y,th]   (radians)
defaults:
  - guide_schema
  - common
  - world: paper
  - follower: paper        # the TRUE follower; the model-based leader also assumes this cost
  - leader: paper          # paper | geodesic | lead (ours: conf/leader/lead.yaml)
  - planner: koopman
  - start: A
  - _self_

model:
  path: models/${planner.learner}/n10000/s0   # learned planners only
bounds:
  path: ""                 # a learned model's error bounds (the calibrate stage's out,
                           # runs/calibrate/<learner>): the lead planner's margins; the pipeline
                           # passes its own, by hand "" plans with none
guidance:
  max_steps: 150
  reach_radius: 0.5        # success: the follower within this distance of the destination
out: runs/guide/${planner.name}/${leader.name}/${start.name}   # as the pipeline's paths
