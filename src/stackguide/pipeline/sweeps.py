"""Every job of a multirun runs, and the sweep ends with one line naming the jobs that did not
succeed.

Hydra's launchers run each job's task inside their own ``except Exception``; a job that ended
with ``sys.exit`` took the whole sweep down (the basic launcher runs jobs in its own process),
and nothing said which jobs never ran. So inside a sweep a job's user error is reported on its
own line, recorded, and the job returns; when the sweep returns, the command reads every job's
record and, if any job failed or never reported, ends with one line naming them, exit 2.

The records live in a folder the command makes for this sweep alone (under TMPDIR, where Hydra's
sweep folders and submitit's job folders go) and removes afterwards. Its path reaches the jobs
by environment variable, which every launcher passes on: the basic launcher runs jobs in this
process, joblib's loky workers and submitit's jobs inherit the environment. One JSON file per
job, ``<job number>.json``: ``{"job": n, "overrides": [...], "error": str | null}``. A sweep
started without the folder (``hydra.mode=MULTIRUN`` in a config, say) ends at its first failed
job, as before. On a cluster the folder must be on the shared file system, as submitit's is:
a job that cannot reach it is named among those that did not run to the end.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

OUTCOMES_ENV = "STACKGUIDE_SWEEP_OUTCOMES"


@contextlib.contextmanager
def outcome_folder() -> Iterator[Path]:
    """A fresh folder for this sweep's job records, exported to its jobs; removed on exit."""
    folder = Path(tempfile.mkdtemp(prefix="stackguide-sweep-"))
    previous = os.environ.get(OUTCOMES_ENV)
    os.environ[OUTCOMES_ENV] = str(folder)
    try:
        yield folder
    finally:
        if previous is None:
            os.environ.pop(OUTCOMES_ENV, None)
        else:
            os.environ[OUTCOMES_ENV] = previous
        shutil.rmtree(folder, ignore_errors=True)


def current_job() -> tuple[int, list[str]] | None:
    """(job number, its overrides) when this process runs a job of a multirun, else None."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return None
    job = HydraConfig.get().job
    return int(job.num), [str(o) for o in HydraConfig.get().overrides.task]


def label(number: int, overrides: list[str]) -> str:
    """'#3 (seed=2 learner=dmd)': a job as the sweep's log names it."""
    return f"#{number} ({' '.join(overrides)})"


def record(error: str | None) -> None:
    """Record this job's outcome (None: it succeeded) for the command that runs the sweep.
    Does nothing outside a multirun or when no command collects the records."""
    job = current_job()
    if job is None or not collecting():
        return
    number, overrides = job
    folder = Path(os.environ[OUTCOMES_ENV])
    tmp = folder / f".{number}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps({"job": number, "overrides": overrides, "error": error}))
    tmp.replace(folder / f"{number}.json")


def failed_jobs(folder: Path | str | None = None) -> list[dict]:
    """The records of the jobs that failed so far, by job number (``folder`` defaults to this
    sweep's, from the environment; none outside a sweep)."""
    folder = folder or os.environ.get(OUTCOMES_ENV)
    if not folder or not Path(folder).is_dir():
        return []
    records = [json.loads(p.read_text()) for p in Path(folder).glob("*.json")]
    return sorted((r for r in records if r["error"] is not None), key=lambda r: r["job"])


def summary(folder: Path, jobs: list[list[str]]) -> str | None:
    """One line naming the failed jobs and those that never reported (skipped, or killed), of
    the sweep's ``jobs`` (each job's overrides, by job number); None when every job succeeded."""
    reported = {int(p.stem) for p in folder.glob("*.json")}
    failed = [label(r["job"], r["overrides"]) for r in failed_jobs(folder)]
    missing = [label(n, overrides) for n, overrides in enumerate(jobs) if n not in reported]
    if not failed and not missing:
        return None
    parts = []
    if failed:
        parts.append(f"{len(failed)} of {len(jobs)} jobs failed: {', '.join(failed)}")
    if missing:
        parts.append(f"{len(missing)} of {len(jobs)} jobs did not run to the end: "
                     f"{', '.join(missing)}")
    return "; ".join(parts)


def collecting() -> bool:
    """Whether a command collects this sweep's job records (its folder exists here)."""
    folder = os.environ.get(OUTCOMES_ENV)
    return bool(folder) and Path(folder).is_dir()
