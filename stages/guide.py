"""Stage `guide`: receding-horizon guidance of the true follower with one planner, one start.

    python stages/guide.py planner=koopman start=A [leader=lead] [model.path=...] [out=...]
    python stages/guide.py planner=model_based start.name=mine start.leader=[1,8,1] \
        start.follower=[0.1,8.5,0.1]
    python stages/guide.py planner=herding leader=lead start.name=three start.leader=[1,8,1] \
        start.followers=[[0.1,8.5,0.1],[1.5,9,0],[0.5,7,1]]     # a group (no_model, herding)

Writes ``<out>/trajectory.npz`` (xl, xf (K+1, 4); ul, uf (K, 2), a group's xf (K+1, k, 4) and
uf (K, k, 2); solve_time (K,) seconds;
iterations (K,); status (K,) strings; fallback (K,) bools), ``<out>/summary.json``,
``<out>/config.json`` (the run's resolved settings, ``stackguide.base.settings``) and
``<out>/trajectory.png``, and one MLflow run (experiment ``guide``) with the summary, per-step
planning time and cumulative control cost, and the plot.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING

# the package first: importing it pins the CPU kernels numpy loads (stackguide.base.kernels)
from stackguide import models
from stackguide.base.io import atomic_dir, json_text, md5, save_npz
from stackguide.base.settings import SETTINGS_FILE, guide_settings, settings_text
from stackguide.control.config import GuideConfig
from stackguide.control.guidance import TrueFollower, guide, summarize
from stackguide.control.planners import make_planner
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import MetricBatch, flatten, tracked_run
from stackguide.plots.figures import guidance_figure

if TYPE_CHECKING:
    import numpy as np

log = logging.getLogger("stackguide.guide")


def run(cfg: GuideConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    world, follower, leader = cfg.world, cfg.follower, cfg.leader
    learned = cfg.planner.kind == "learned"
    record = guide_settings(cfg)
    tags = {"planner": cfg.planner.name, "start": cfg.start.name, "leader": cfg.leader.name,
            "out": cfg.out, "bounds": cfg.bounds.path}
    model = None
    if learned:
        model = models.load(cfg.model.path)
        tags |= {"learner": model.learner, "model_path": cfg.model.path,
                 "model_md5": md5(f"{cfg.model.path}/model.safetensors")}
    with tracked_run("guide", cell=f"guide:{cfg.out}",
                     run_name=f"{cfg.leader.name}/{cfg.planner.name}/{cfg.start.name}", tags=tags,
                     params=flatten(record)) as active:
        start = time.perf_counter()
        planner = make_planner(cfg.planner, world, leader, follower, model,
                               cfg.bounds.margins(cfg.planner, leader),
                               group=cfg.group if cfg.start.group else None)
        build_seconds = time.perf_counter() - start
        xl0, xf0 = cfg.start.states()
        result = guide(planner, world, xl0, xf0, TrueFollower(follower, world),
                       max_steps=cfg.guidance.steps_for(len(cfg.start.follower_starts)),
                       reach_radius=cfg.guidance.reach_radius,
                       progress=True)
        summary = summarize(result, world, leader) | {
            "planner": cfg.planner.name, "start": cfg.start.name, "leader": cfg.leader.name,
            "solver": "lead" if leader.uses_lead else cfg.planner.solver.name,
            "build_seconds": build_seconds, "mlflow_run_id": active.info.run_id}
        title = (f"{cfg.planner.name} ({cfg.leader.name}), start {cfg.start.name}: "
                 f"{result.reason} after {result.steps} steps")
        figure = guidance_figure(world, result.xl, result.xf, title)
        with atomic_dir(cfg.out, stage="guide") as tmp:
            save_npz(tmp / "trajectory.npz", {
                "xl": result.xl, "xf": result.xf, "ul": result.ul, "uf": result.uf,
                "solve_time": result.solve_time, "iterations": result.iterations,
                "status": result.status, "fallback": result.fallback})
            (tmp / "summary.json").write_text(json_text(summary))
            (tmp / SETTINGS_FILE).write_text(settings_text(record))
            figure.savefig(tmp / "trajectory.png", dpi=120)
        log_run(active.info.run_id, summary, result.solve_time,
                leader.control_cost(result.ul).cumsum())
        mlflow.log_artifact(f"{cfg.out}/trajectory.png")
        log.info("%s from %s: %s after %d steps, final distance %.3f, planning median %.2f ms "
                 "(p95 %.2f), %d failed solves -> %s", cfg.planner.name, cfg.start.name,
                 result.reason, result.steps, summary["final_distance"],
                 summary["planning_ms_median"], summary["planning_ms_p95"],
                 summary["failed_solves"], cfg.out)


def log_run(run_id: str, summary: dict, solve_time: np.ndarray, control_cost: np.ndarray):
    """Summary numbers as metrics, and the per-step series (planning time, cumulative control
    cost) in batched writes."""
    import mlflow  # heavy: see stackguide.pipeline.tracking
    mlflow.log_metrics({k: float(v) for k, v in summary.items()
                        if isinstance(v, int | float) and not isinstance(v, str)})
    for i, numbers in enumerate(summary.get("followers", [])):  # a group's, per follower
        mlflow.log_metrics({f"follower{i}_{k}": float(v) for k, v in numbers.items()})
    mlflow.set_tag("reason", summary["reason"])
    batch = MetricBatch(run_id)
    for k, (t, c) in enumerate(zip(solve_time, control_cost, strict=True)):
        batch({"planning_ms": 1e3 * t, "cumulative_control_cost": c}, k)
    batch.flush()


main = stage_main("guide", GuideConfig, run)

if __name__ == "__main__":
    main()
