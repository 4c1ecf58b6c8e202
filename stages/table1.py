"""Stage `table1`: Table 1 (per learner and N, mean (std) over seeds) from the saved models.

    python stages/table1.py [models=models] [out=reports/tables]

Writes table1.csv, table1.md and spectrum.csv (eigenvalues of A of the lifted models) from
the models' model.json only; see stackguide.summary.
"""

import logging
from pathlib import Path

from stackguide.analysis import tables
from stackguide.base.errors import StageError
from stackguide.base.io import atomic_files, write_text
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run

log = logging.getLogger("stackguide.table1")


def run(cfg: tables.Table1Config) -> None:
    with tracked_run("table1", cell=f"table1:{Path(cfg.out).resolve()}", run_name="table1",
                     tags={"models": cfg.models, "out": cfg.out}):
        write(cfg)


def write(cfg: tables.Table1Config) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    records = tables.collect(cfg.models)
    if not records:
        raise StageError(f"models={cfg.models!r}: no saved models (*/n*/s*/model.json)")
    out = Path(cfg.out)
    table = tables.table1(records)
    with atomic_files(out) as tmp:  # all three files or none
        table.to_csv(tmp / "table1.csv", index=False, float_format="%.6g")
        write_text(tmp / "table1.md", tables.markdown(table))
        tables.spectra(records).to_csv(tmp / "spectrum.csv", index=False, float_format="%.6g")
    mlflow.log_metrics({"models": len(records), "cells": len(table)})
    for name in ("table1.csv", "table1.md", "spectrum.csv"):
        mlflow.log_artifact(str(out / name))
    log.info("table 1 of %d models (%d cells) -> %s", len(records), len(table), out)


main = stage_main("table1", tables.Table1Config, run)

if __name__ == "__main__":
    main()
