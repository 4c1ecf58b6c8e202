"""MLflow helpers: one experiment per stage kind, runs that never stay RUNNING.

Tracking URI: ``MLFLOW_TRACKING_URI`` if set, else a SQLite store ``mlflow.db`` in the working
folder with artifacts in ``mlartifacts/`` beside it. Every run carries the tag
``stackguide.cell`` naming what it produced; a new run of the same cell first marks any stale
RUNNING run of that cell (left by a killed process) as KILLED.
"""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from stackguide.base.interrupts import Terminated

log = logging.getLogger(__name__)

CELL_TAG = "stackguide.cell"


def tracking_uri() -> str:
    """The MLflow tracking URI in use."""
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{Path.cwd() / 'mlflow.db'}"


def _is_local_store(uri: str) -> bool:
    return uri.startswith("sqlite:") or uri.startswith("file:") or "://" not in uri


def ensure_store() -> None:
    """Create (and migrate) the tracking store now, e.g. before parallel jobs start: two
    processes that both create a new SQLite store at once collide in its migrations."""
    import mlflow

    mlflow.MlflowClient(tracking_uri()).search_experiments(max_results=1)


def experiment_id(name: str) -> str:
    """Point MLflow at the tracking URI and return the id of experiment ``name`` (created once)."""
    import mlflow

    uri = tracking_uri()
    mlflow.set_tracking_uri(uri)
    exp = mlflow.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    location = None
    if _is_local_store(uri):
        root = os.environ.get("STACKGUIDE_ARTIFACT_ROOT") or str(Path.cwd() / "mlartifacts")
        location = (Path(root) / name).resolve().as_uri()
    try:
        return mlflow.create_experiment(name, artifact_location=location)
    except Exception:  # created meanwhile by a parallel job
        exp = mlflow.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def git_sha() -> str:
    """HEAD's commit, with ``-dirty`` when the work tree has changes; 'unknown' outside git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def kill_stale_runs(exp_id: str, cell: str) -> int:
    """Mark RUNNING runs of ``cell`` (left by killed processes) as KILLED; returns how many.

    The cell (an output path: any characters) is matched here, not in the filter string, which
    has no escape for a quote: ``out=/tmp/it's`` broke the search.
    """
    import mlflow

    client = mlflow.MlflowClient()
    running = client.search_runs([exp_id], filter_string="attributes.status = 'RUNNING'",
                                 max_results=50000)
    stale = [run for run in running if run.data.tags.get(CELL_TAG) == cell]
    for run in stale:
        client.set_terminated(run.info.run_id, status="KILLED")
        log.warning("marked stale run %s of %s as KILLED", run.info.run_id, cell)
    return len(stale)


@contextlib.contextmanager
def tracked_run(experiment: str, cell: str, run_name: str | None = None,
                tags: Mapping[str, Any] | None = None, params: Mapping[str, Any] | None = None,
                parent_run_id: str | None = None) -> Iterator[Any]:
    """Start an MLflow run that ends FINISHED, FAILED (exception) or KILLED (signal, Ctrl-C)."""
    import mlflow

    exp_id = experiment_id(experiment)
    kill_stale_runs(exp_id, cell)
    all_tags = {CELL_TAG: cell, "git_sha": git_sha(), **{k: str(v) for k, v in
                                                          (tags or {}).items()}}
    if parent_run_id:
        all_tags["mlflow.parentRunId"] = parent_run_id
    run = mlflow.start_run(experiment_id=exp_id, run_name=run_name, tags=all_tags,
                           nested=parent_run_id is not None)
    try:
        if params:
            mlflow.log_params({k: _param(v) for k, v in params.items()})
        yield run
    except (KeyboardInterrupt, Terminated):
        mlflow.end_run(status="KILLED")
        raise
    except BaseException:
        mlflow.end_run(status="FAILED")
        raise
    else:
        mlflow.end_run(status="FINISHED")


def _param(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 6000 else text[:5997] + "..."


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> {'a.b.c': value} (lists kept as values)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def log_artifact_bytes(name: str, data: bytes, artifact_path: str | None = None) -> None:
    """Log in-memory bytes as an artifact file called ``name``."""
    import mlflow

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / name
        f.write_bytes(data)
        mlflow.log_artifact(str(f), artifact_path=artifact_path)
