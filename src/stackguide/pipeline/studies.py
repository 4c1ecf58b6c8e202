"""The body of the study stages: run a campaign's jobs, write its folder as a whole, track it;
keep the chunks already run beside it until then, so a killed study resumes."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import pickle
import shutil
import time
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from stackguide.analysis.campaign import CHUNK_RUNS, chunk_jobs, run_jobs
from stackguide.analysis.jobs import make_jobs
from stackguide.analysis.study_config import StudyConfig
from stackguide.analysis.study_rows import ERROR, summarize_runs
from stackguide.base.errors import StageError
from stackguide.base.io import (
    MARKER,
    OutputError,
    atomic_dir,
    json_text,
    marker_bytes,
    marker_stage,
    save_npz,
)
from stackguide.base.settings import SETTINGS_FILE, settings_text, study_settings
from stackguide.pipeline.tracking import flatten, tracked_run

log = logging.getLogger(__name__)


def write_study(out: str | Path, rows: list[dict], settings: dict, stage: str) -> list[dict]:
    """Write ``<out>/`` as a whole from the study's rows (``result_row`` / ``error_row``) and
    return its summary cells (``summarize_runs``).

    Files: results.csv (one row per run: ``summarize``'s numbers, ``classify_run``'s
    ``failure``, ``min_distance``, ``success_r0.5``, ``success_r1.0``, the labels,
    ``collision``, ``build_seconds`` and ``error_message``, "" unless the run raised; then
    reason and failure are ``error`` and the numbers NaN), summary.csv / summary.json (per
    cell), trajectories.npz (xl, xf (runs, K_max+1, 4) padded with NaN; steps (runs,); a study
    of groups: xf (runs, K_max+1, k_max, 4) and followers (runs,)) and
    config.json (``settings``: the study's resolved settings, ``stackguide.base.settings``); the
    folder's marker names ``stage``.
    """
    summary = summarize_runs(rows)
    table = pd.DataFrame([{k: v for k, v in r.items() if k not in ("xl", "xf")} for r in rows])
    ran = next((r for r in rows if r["failure"] != ERROR), None)
    if ran is not None:  # the columns in a run row's order, whichever rows are errors
        table = table[[k for k in ran if k not in ("xl", "xf")]]
    steps = max(len(r["xl"]) for r in rows)
    groups = "followers" in table  # a study of groups: x^F (runs, K_max+1, k_max, 4)
    width = (int(table["followers"].max()),) if groups else ()
    xl = np.full((len(rows), steps, 4), np.nan)
    xf = np.full((len(rows), steps, *width, 4), np.nan)
    for k, r in enumerate(rows):
        xl[k, :len(r["xl"])] = r["xl"]
        if groups:  # one follower's (K+1, 4) is a group of one
            run = r["xf"].reshape(len(r["xf"]), -1, 4)
            xf[k, :len(run), :run.shape[1]] = run
        else:
            xf[k, :len(r["xf"])] = r["xf"]
    arrays = {"xl": xl, "xf": xf, "steps": table["steps"].to_numpy()}
    if groups:
        arrays["followers"] = table["followers"].to_numpy()
    with atomic_dir(out, stage=stage) as tmp:
        table.to_csv(tmp / "results.csv", index=False, float_format="%.6g")
        pd.DataFrame(summary).to_csv(tmp / "summary.csv", index=False, float_format="%.6g")
        (tmp / "summary.json").write_text(json_text(summary, sort_keys=False))
        save_npz(tmp / "trajectories.npz", arrays)
        (tmp / SETTINGS_FILE).write_text(settings_text(settings))
    return summary


PARTIAL = ".partial"  # <out>.partial/: the chunks of an unfinished study


class PartialStudy:
    """The chunks of a study already run, kept in ``<out>.partial/`` (a folder of ours: its
    marker names stage ``<name>.partial``) until the study's folder is written, so a killed
    study resumes where it stopped.

    ``study.json`` holds the key of the study (sha256 of its settings without where it runs,
    with ``CHUNK_RUNS`` and its chunk count); each finished chunk is ``chunk-<i>.pkl`` (its
    rows, written atomically). A partial folder of other settings is ours and stale: replaced,
    with a warning; a folder of that name that is not ours stops the stage (StageError).
    """

    def __init__(self, cfg: StudyConfig, chunks: int) -> None:
        self.folder = Path(f"{cfg.out}{PARTIAL}")
        self.stage = f"{cfg.name}{PARTIAL}"
        settings = study_settings(dataclasses.replace(cfg, backend="local", scheduler=""))
        text = json_text({"settings": settings, "chunk_runs": CHUNK_RUNS, "chunks": chunks})
        self.key = hashlib.sha256(text.encode()).hexdigest()

    def check(self) -> None:
        """StageError unless ``<out>.partial`` is absent or ours (before any work)."""
        if self.folder.exists() and marker_stage(self.folder) != self.stage:
            raise StageError(f"{self.folder}: a folder this study did not write, where it keeps "
                             f"its unfinished runs; move it away or set out=... elsewhere")

    def open(self) -> dict[int, list[dict]]:
        """The chunks an earlier attempt of this study finished (index -> rows); a stale
        folder (other settings) is removed. The folder is made by the first ``save``."""
        self.check()
        if not self.folder.exists():
            return {}
        if _read_json(self.folder / "study.json").get("key") == self.key:
            return {int(p.stem.split("-")[1]): pickle.loads(p.read_bytes())
                    for p in sorted(self.folder.glob("chunk-*.pkl"))}
        log.warning("%s: partial runs of other settings, discarded", self.folder)
        shutil.rmtree(self.folder)
        return {}

    def save(self, index: int, rows: list[dict]) -> None:
        """Keep a finished chunk: written beside, then renamed (a kill leaves none half)."""
        path = self.folder / f"chunk-{index}.pkl"
        tmp = path.with_suffix(".tmp")
        try:
            if not self.folder.exists():
                self.folder.mkdir(parents=True)
                (self.folder / MARKER).write_bytes(marker_bytes(self.stage, ["study.json"]))
                (self.folder / "study.json").write_text(json_text({"key": self.key}))
            tmp.write_bytes(pickle.dumps(rows, protocol=pickle.HIGHEST_PROTOCOL))
            os.replace(tmp, path)
        except OSError as err:
            raise OutputError(f"cannot write {path}: {err.strerror or err}") from err

    def close(self) -> None:
        """Remove the folder, if any (the study is written)."""
        if self.folder.exists():
            shutil.rmtree(self.folder)


def _read_json(path: Path) -> dict:
    try:
        found = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):
        return {}
    return found if isinstance(found, dict) else {}


def run_stage(cfg: StudyConfig) -> None:
    """The body of the study stages: run every job, write ``<out>/`` as a whole
    (``write_study``: results.csv, summary.csv / summary.json, trajectories.npz and the
    resolved settings in config.json), track one MLflow run (experiment ``study``) with each
    cell's success rate. A study with errors is still written whole. Each chunk is kept in
    ``<out>.partial/`` as it ends (``PartialStudy``); a rerun of the same study after a kill
    runs only the chunks missing there.
    """
    import mlflow  # heavy: see stackguide.pipeline.tracking
    jobs = make_jobs(cfg)
    chunks = len(chunk_jobs(jobs))
    partial = PartialStudy(cfg, chunks)
    partial.check()
    record = {"starts": cfg.starts, "spread": cfg.spread, "conditions": cfg.conditions,
              "models": cfg.models, "guidance": cfg.guidance, "seed": cfg.seed,
              "planners": sorted(cfg.planners)}
    params = flatten({k: (asdict(v) if is_dataclass(v) else v) for k, v in record.items()
                      if k != "conditions"})
    params["conditions"] = [c.name for c in cfg.conditions]
    out = Path(cfg.out)
    with tracked_run("study", cell=f"study:{out.resolve()}", run_name=cfg.name,
                     tags={"study": cfg.name}, params=params):
        start = time.perf_counter()
        done = partial.open()
        if done:
            log.info("%s: resuming, %d of %d chunks already run (%s)", cfg.name, len(done),
                     chunks, partial.folder)
        rows = run_jobs(cfg, jobs, done=done, finished=partial.save)
        seconds = time.perf_counter() - start
        summary = write_study(out, rows, study_settings(cfg), cfg.name)
        partial.close()
        errors = sum(r["failure"] == ERROR for r in rows)
        mlflow.log_metrics({"study_seconds": seconds, "runs": len(rows), "errors": errors} | {
            f"success_rate.{s['condition']}.{s['planner']}.s{s['model_seed']}": s["success_rate"]
            for s in summary})
        mlflow.log_artifacts(str(out), artifact_path=cfg.name)
    for s in summary:
        log.info("%s %s seed %s: %d/%d reached [%.2f, %.2f], collisions %d/%d", s["condition"],
                 s["planner"], s["model_seed"], s["successes"], s["runs"], s["success_lo"],
                 s["success_hi"], s["collision_leader"], s["collision_follower"])
    if errors:
        log.warning("%s: %d of %d runs failed with an error (failure 'error' in %s)",
                    cfg.name, errors, len(rows), out / "results.csv")
    log.info("%s: %d runs in %.0f s -> %s", cfg.name, len(rows), seconds, out)
