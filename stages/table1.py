"""Stage `table1`: Table 1 (per learner and N, mean (std) over seeds) from the saved models.

    python stages/table1.py [models=models] [out=reports/tables]

Writes table1.csv, table1.md and spectrum.csv (eigenvalues of A of the lifted models) from
the models' model.json only; see stackguide.summary.
"""

import logging
from pathlib import Path

from stackguide import summary
from stackguide.cli import StageError, stage_main
from stackguide.io import atomic_path, write_text

log = logging.getLogger("stackguide.table1")


def run(cfg: summary.Table1Config) -> None:
    records = summary.collect(cfg.models)
    if not records:
        raise StageError(f"models={cfg.models!r}: no saved models (*/n*/s*/model.json)")
    out = Path(cfg.out)
    table = summary.table1(records)
    with atomic_path(out / "table1.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    write_text(out / "table1.md", summary.markdown(table))
    with atomic_path(out / "spectrum.csv") as tmp:
        summary.spectra(records).to_csv(tmp, index=False, float_format="%.6g")
    log.info("table 1 of %d models (%d cells) -> %s", len(records), len(table), out)


main = stage_main("table1", summary.Table1Config, run)

if __name__ == "__main__":
    main()
