"""Stage `calibrate`: split-conformal error bounds of a learned model's k-step predictions.

    python stages/calibrate.py planner=dmd model.path=models/dmd/n10000/s0 [out=...] [delta=0.05]
        [calibration.seed=1001 calibration.runs=60 coverage.seed=1002 coverage.runs=60]

Runs the lead planner with the model on the true follower from the calibration set's and the
coverage set's start pairs, scores every window's k-step position error (k = 1..H) and writes
``<out>/`` as a whole (stackguide.analysis.conformal):

* ``bounds.json``: ``{"delta": d, "radius_m": [r_1, ..., r_H]}`` (``control.bounds.load_bounds``);
* ``calibration.json``: the windows per k, the conformal ranks, the held-out coverage per k,
  the sets (seeds, runs, steps, outcomes), the model (folder, learner, world, data md5);
* ``calibration.csv``: one row per k of those numbers;
* ``errors.npz``: every window's k-step error of both sets (``conformal.error_arrays``), from
  which the radii and the coverage can be recomputed;
* ``config.json``: the resolved settings.

One MLflow run (experiment ``calibrate``) with the radii and coverage as metrics and the folder
as artifacts.
"""

import logging
from pathlib import Path

from stackguide import models
from stackguide.analysis.conformal import (
    STAGE,
    CalibrateConfig,
    bounds_record,
    error_arrays,
    model_record,
    report,
    run_calibration,
    settings,
)
from stackguide.base.io import atomic_dir, json_text, md5, save_npz
from stackguide.base.settings import SETTINGS_FILE, settings_text
from stackguide.control.bounds import BOUNDS_FILE
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import flatten, tracked_run

log = logging.getLogger("stackguide.calibrate")


def run(cfg: CalibrateConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    import pandas as pd  # after the package's import (its CPU kernel pins)

    model = models.load(cfg.model.path)
    record = settings(cfg)
    tags = {"learner": model.learner, "planner": cfg.planner.name, "leader": cfg.leader.name,
            "model_path": cfg.model.path, "out": cfg.out,
            "model_md5": md5(f"{cfg.model.path}/model.safetensors")}
    out = Path(cfg.out)
    with tracked_run(STAGE, cell=f"{STAGE}:{out.resolve()}", run_name=cfg.planner.name,
                     tags=tags, params=flatten(record)):
        result, sets, seconds = run_calibration(cfg)
        summary = report(cfg, result, sets, model_record(model, cfg.model.path), seconds)
        with atomic_dir(out, stage=STAGE) as tmp:
            (tmp / BOUNDS_FILE).write_text(json_text(bounds_record(result), sort_keys=False))
            (tmp / "calibration.json").write_text(json_text(summary, sort_keys=False))
            pd.DataFrame(result.rows()).to_csv(tmp / "calibration.csv", index=False,
                                               float_format="%.6g")
            save_npz(tmp / "errors.npz", error_arrays(sets, result.horizon))
            (tmp / SETTINGS_FILE).write_text(settings_text(record))
        metrics = {"seconds": seconds, "coverage_min": min(result.coverage),
                   "coverage_max": max(result.coverage),
                   "runs": sum(len(v) for v in sets.values())}
        for k in range(result.horizon):
            metrics |= {f"radius_m_k{k + 1}": result.radius_m[k],
                        f"coverage_k{k + 1}": result.coverage[k],
                        f"windows_k{k + 1}": result.windows_calibration[k]}
        mlflow.log_metrics(metrics)
        mlflow.log_artifacts(str(out), artifact_path=STAGE)
    radii = " ".join(f"{r:.3f}" for r in result.radius_m)
    cover = " ".join(f"{c:.3f}" for c in result.coverage)
    log.info("%s: radii (m, k = 1..%d, delta %g) %s; held-out coverage %s; %d + %d runs in "
             "%.0f s -> %s", cfg.planner.name, result.horizon, cfg.delta, radii, cover,
             len(sets["calibration"]), len(sets["coverage"]), seconds, out)
    off = [k + 1 for k, ok in enumerate(result.within_target()) if not ok]
    if off:
        log.warning("%s: held-out coverage outside %.2f +- %.2f at k = %s (%s)",
                    cfg.planner.name, 1 - cfg.delta, summary["coverage_tolerance"],
                    ", ".join(map(str, off)), out / "calibration.csv")


main = stage_main(STAGE, CalibrateConfig, run)

if __name__ == "__main__":
    main()
