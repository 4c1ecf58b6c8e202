"""Stage `robustness`: a study of many closed-loop guidance runs (see conf/robustness.yaml).

    python stages/robustness.py [starts.count=...] [models.dir=...] [workers=...] [out=...]

Writes <out>/results.csv (one row per run), summary.csv and summary.json (per condition,
planner and model seed: success rate with its Wilson 95% interval, collisions, the count of each
failure kind, success within 0.5 and 1.0) and trajectories.npz; see stackguide.campaign.
"""

from stackguide.campaign import StudyConfig, run_stage
from stackguide.cli import stage_main

main = stage_main("robustness", StudyConfig, run_stage)

if __name__ == "__main__":
    main()
