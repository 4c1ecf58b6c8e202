"""Stage `report`: reports/study.md and a self-contained reports/study.html, regenerated from
the stage outputs only (Table 1, metrics/, runs/), plus reports/numbers.json with every headline
number the report prints and the figures under reports/figures/.

    python stages/report.py [tables=...] [metrics=...] [runs=...] [out=reports]
"""

import logging
from pathlib import Path

from stackguide.base.errors import StageError
from stackguide.base.io import atomic_files, json_text, write_text
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run
from stackguide.report.study import Inputs, ReportConfig, build

log = logging.getLogger("stackguide.report.document")


def run(cfg: ReportConfig) -> None:
    with tracked_run("report", cell=f"report:{Path(cfg.out).resolve()}", run_name="report",
                     tags={"profile": cfg.profile, "out": cfg.out}):
        write(cfg)


def write(cfg: ReportConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    try:
        inputs = Inputs.load(cfg)
    except FileNotFoundError as err:
        raise StageError(f"missing input {err.filename}: run the stages before the report "
                         "(dvc repro)") from err
    out = Path(cfg.out)
    with atomic_files(out) as tmp:  # the pages, their numbers and figures: all or none
        doc, numbers = build(cfg, inputs, tmp)
        write_text(tmp / "study.md", doc.to_markdown())
        write_text(tmp / "study.html", doc.to_html(tmp))
        write_text(tmp / "numbers.json", json_text(numbers))
    verdicts = list(numbers["claims"].values())
    mlflow.log_metrics({"claims": len(verdicts), "reproduced": verdicts.count("reproduced"),
                        "partly_reproduced": verdicts.count("partly reproduced")})
    for name in ("study.md", "study.html", "numbers.json"):
        mlflow.log_artifact(str(out / name))
    log.info("report -> %s: %d claims, %d reproduced, %d partly", out / "study.md",
             len(verdicts), verdicts.count("reproduced"), verdicts.count("partly reproduced"))


main = stage_main("report", ReportConfig, run)

if __name__ == "__main__":
    main()
