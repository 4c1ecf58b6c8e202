"""Stage `study`: many closed-loop guidance runs, one study per config in conf/ (each extends
conf/study_base.yaml): random_starts (the default), random_starts_geodesic, random_starts_lead,
random_starts_lead_paper_like, no_guidance, robustness, robustness_lead, multi_follower (groups of
followers).

    python stages/study.py [--config-name <study>] [starts.count=...] [models.dir=...]
                           [workers=...] [out=...]

Writes <out>/results.csv (one row per run), summary.csv and summary.json (per condition,
planner and model seed: success rate with its Wilson 95% interval, collisions, the count of each
failure kind, success within 0.5 and 1.0), trajectories.npz and config.json; see
stackguide.analysis.campaign and stackguide.pipeline.studies.
"""

from stackguide.analysis.study_config import StudyConfig
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.studies import run_stage

main = stage_main("study", StudyConfig, run_stage, config="random_starts")

if __name__ == "__main__":
    main()
