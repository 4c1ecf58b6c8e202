"""Stage `headline`: the study's few headline numbers, the files `dvc metrics show` prints.

    python stages/headline.py [metrics=metrics] [runs=runs] [numbers=reports/numbers.json]
        [out=metrics/headline]

Reads prediction.json and ablation.json, each study's summary.csv and the report's
numbers.json, and writes one small JSON file per source under <out> (stackguide.analysis
.headline says which number each holds); all files or none.
"""

import logging
from pathlib import Path

from stackguide.analysis import headline
from stackguide.base.io import atomic_files, write_json
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run

log = logging.getLogger("stackguide.headline")


def run(cfg: headline.HeadlineConfig) -> None:
    with tracked_run("headline", cell=f"headline:{Path(cfg.out).resolve()}",
                     run_name="headline", tags={"out": cfg.out},
                     params={"studies": list(cfg.studies)}):
        write(cfg)


def write(cfg: headline.HeadlineConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    files = headline.headline(cfg)
    out = Path(cfg.out)
    with atomic_files(out) as tmp:
        for name, numbers in files.items():
            write_json(tmp / name, numbers)
    mlflow.log_metrics({f"{name.removesuffix('.json')}.{key}": value
                        for name, numbers in files.items() for key, value in numbers.items()})
    log.info("%d headline files -> %s", len(files), out)


main = stage_main("headline", headline.HeadlineConfig, run)

if __name__ == "__main__":
    main()
