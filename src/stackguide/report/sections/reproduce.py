"""Section "Reproduce and browse": the commands and where the runs are, from no stage output."""

from __future__ import annotations

from stackguide.report.document import Bullets, Code, Heading


def section() -> list:
    """How to rerun the study and browse its runs (MLflow, DVC)."""
    return [Heading("Reproduce and browse"), Code(
        "make study                      # the whole study (dvc repro)\n"
        "make quick                      # the same pipeline at toy scale, under quick/\n"
        "dvc metrics show                # headline numbers\n"
        "dvc plots show                  # prediction error curves\n"
        "mlflow ui --backend-store-uri sqlite:///mlflow.db   # every run: params, curves, "
        "artifacts"), Bullets([
            "MLflow experiments: `generate`, `train` (a parent run per cell, a child per seed), "
            "`evaluate`, `guide` (one run per leader problem, planner and start), `study`.",
            "Each model folder's `model.json` names the MLflow run that trained it; each "
            "guidance `summary.json` names its run, and its `config.json` (like each study's) "
            "holds the settings it ran with."])]
