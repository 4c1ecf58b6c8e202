"""Stage `no_guidance`: a study of many closed-loop guidance runs (see conf/no_guidance.yaml).

    python stages/no_guidance.py [starts.count=...] [models.dir=...] [workers=...] [out=...]

Writes <out>/results.csv (one row per run), summary.csv and summary.json (per condition,
planner and model seed: success rate with its Wilson 95% interval, collisions, the count of each
failure kind, success within 0.5 and 1.0) and trajectories.npz; see stackguide.campaign.
"""

from stackguide.analysis.campaign import StudyConfig
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.studies import run_stage

main = stage_main("no_guidance", StudyConfig, run_stage)

if __name__ == "__main__":
    main()
