"""Stage `ablation`: the fast Koopman preset against the authors' protocol, same data and seeds.

    python stages/ablation.py [models=models] [n=10000] [seeds=[0,1,2]] [out=metrics]

Reads the models' model.json only (the held-out errors and train times their training runs
measured) and writes <out>/ablation.csv and <out>/ablation.json.
"""

import logging
from pathlib import Path

from stackguide.analysis import tables
from stackguide.base.errors import StageError
from stackguide.base.io import atomic_files, write_json
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run

log = logging.getLogger("stackguide.ablation")


def run(cfg: tables.AblationConfig) -> None:
    with tracked_run("ablation", cell=f"ablation:{Path(cfg.out).resolve()}", run_name="ablation",
                     tags={"models": cfg.models, "out": cfg.out},
                     params={"learners": list(cfg.learners), "n": cfg.n,
                             "seeds": list(cfg.seeds)}):
        write(cfg)


def write(cfg: tables.AblationConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    try:
        table = tables.ablation(tables.collect(cfg.models), list(cfg.learners), cfg.n,
                                 list(cfg.seeds))
    except ValueError as err:
        raise StageError(f"models={cfg.models!r}: {err}") from err
    out = Path(cfg.out)
    with atomic_files(out) as tmp:  # both files or none
        table.to_csv(tmp / "ablation.csv", index=False, float_format="%.6g")
        write_json(tmp / "ablation.json",
                   {r["learner"]: r for r in table.to_dict(orient="records")})
    mlflow.log_metrics({f"{r['learner']}.{key}": r[f"{key}_mean"]
                        for r in table.to_dict(orient="records")
                        for key in ("err_pos_10", "train_seconds")})
    for name in ("ablation.csv", "ablation.json"):
        mlflow.log_artifact(str(out / name))
    log.info("ablation of %s at n%d, seeds %s -> %s", list(cfg.learners), cfg.n,
             list(cfg.seeds), out)


main = stage_main("ablation", tables.AblationConfig, run)

if __name__ == "__main__":
    main()
