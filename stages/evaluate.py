"""Stage `evaluate`: open-loop prediction errors of every trained model on the held-out set.

    python stages/evaluate.py [data.path=...] [models=models] [out=metrics]

Writes, under out/: prediction.json (headline numbers, `dvc metrics show`), prediction_steps.csv
(mean, std, 95% interval over seeds per learner, N and step k = 1..30; `dvc plots`),
prediction_models.csv (one row per model), prediction_single.csv (step-wise errors along one
test trajectory: the paper's Fig. 3b) and prediction_paper.csv (the paper's Fig. 3a protocol:
error at step 10 averaged over the first 20 test trajectories, per model).
"""

import logging
import time
from pathlib import Path

from stackguide.analysis import prediction
from stackguide.base.errors import StageError, require
from stackguide.base.io import atomic_files, md5, write_json
from stackguide.data import trajectories as datamod
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run

log = logging.getLogger("stackguide.evaluate")


def run(cfg: prediction.EvaluateConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    try:
        data = datamod.load(cfg.data.path)
    except datamod.DataFileError as err:
        raise StageError(str(err)) from err
    _, test_idx = datamod.split(data, data.n, seed=0)  # the test set does not depend on N/seed
    test = data.subset(test_idx)
    # what the config can only be checked against once the data file is known
    require(cfg.horizon <= data.length, "horizon", cfg.horizon,
            f"at most {data.length}, the steps per trajectory in {cfg.data.path}")
    require(cfg.single_trajectory < test.n, "single_trajectory", cfg.single_trajectory,
            f"an index below {test.n}, the test trajectories of {cfg.data.path}")
    out, digest = Path(cfg.out), md5(cfg.data.path)
    prediction.check_own_data(cfg, digest)
    with tracked_run("evaluate", cell=f"evaluate:{out.resolve()}", run_name="evaluate",
                     tags={"data_md5": digest, "allow_other_data": cfg.allow_other_data},
                     params={"horizon": cfg.horizon, "learners": cfg.learners,
                             "test_trajectories": test.n}):
        start = time.perf_counter()
        result = prediction.evaluate(cfg, data, test, digest)
        per_model = result["per_model"]
        if per_model.empty:
            raise StageError(f"models={cfg.models!r}: no saved models of {cfg.learners}")
        steps = prediction.summarize(per_model, cfg.horizon)
        summary = prediction.metrics_summary(per_model, steps)
        tables = {"prediction_steps.csv": steps, "prediction_models.csv": per_model,
                  "prediction_single.csv": result["single"],
                  "prediction_paper.csv": per_model[["learner", "n", "seed", "paper_state",
                                                     "paper_pos", "paper_head"]]}
        with atomic_files(out) as tmp:  # all five files or none
            for name, table in tables.items():
                table.to_csv(tmp / name, index=False, float_format="%.6g")
            write_json(tmp / "prediction.json", summary)
        seconds = time.perf_counter() - start
        mlflow.log_metrics({"models": len(per_model), "evaluate_seconds": seconds})
        mlflow.log_artifacts(str(out), artifact_path="metrics")
    log.info("evaluated %d models on %d test trajectories in %.1f s -> %s", len(per_model),
             test.n, seconds, out)


main = stage_main("evaluate", prediction.EvaluateConfig, run)

if __name__ == "__main__":
    main()
