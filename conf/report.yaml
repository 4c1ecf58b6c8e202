# Stage `report`: the study's report from the stage outputs only.
defaults:
  - report_schema
  - common
  - world: paper
  - _self_
profile: full
tables: reports/tables
metrics: metrics
runs: runs
planners: [koopman, nn, dmd, edmdc, model_based]
starts: [A, B, C]
detail_start: C          # the paper's Fig. 5 start
speedup_rule: 0.5        # the planning-time claim holds if Koopman's median <= 0.5 x baseline's
gif: {planner: koopman, start: A}
out: reports
