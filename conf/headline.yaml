# Stage `headline`: python stages/headline.py [metrics=metrics] [runs=runs] [out=metrics/headline]
defaults:
  - headline_schema
  - common
  - _self_
metrics: metrics
runs: runs
studies: [random_starts, random_starts_geodesic, random_starts_lead,
          random_starts_lead_paper_like, no_guidance, robustness, robustness_lead]
group_studies: {multi_follower: k3}   # the success of three followers
numbers: reports/numbers.json
out: metrics/headline
