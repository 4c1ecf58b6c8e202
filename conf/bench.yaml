# Stage `bench`: planning time per step of every planner under every leader problem, in one
# process and one thread, interleaved by start (stackguide.bench.timing). The report's timing
# tables and the paper's planning-time claim read its outputs, metrics/bench.json and
# metrics/bench_steps.csv; the studies' own times are times under parallel load.
#   python stages/bench.py [random.count=20] [models.dir=models] [out=metrics]
defaults:
  - bench_schema
  - common
  - world: paper
  - follower: paper
  - leader@problems.paper: paper
  - leader@problems.geodesic: geodesic
  - leader@problems.lead: lead
  - planner@planners.koopman: koopman
  - planner@planners.nn: nn
  - planner@planners.dmd: dmd
  - planner@planners.edmdc: edmdc
  - planner@planners.model_based: model_based
  - planner@planners.no_model: no_model
  - _self_
named: [A, B, C]   # conf/start/<name>.yaml
# the first `count` pairs of the hard start set of the evaluation seed (as the lead studies')
random: {kind: hard, count: 20, seed: 2027, leader_radius: 2.0, min_goal_distance: 2.0}
models: {dir: models, n: 10000, seed: 0, bounds: runs/calibrate}
guidance: {max_steps: 150, reach_radius: 0.5}
bootstrap: {resamples: 2000, seed: 0, confidence: 0.95}
out: metrics
