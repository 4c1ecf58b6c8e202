"""Where a study runs does not change what it finds: the same rows on one local worker, on a
Dask cluster (a ``distributed.LocalCluster`` started here), and after a kill and a resume on
two workers; local workers die with the study's process; a folder the study did not write where
it keeps its unfinished runs stops it."""

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import forkserver
import numpy as np
import pandas as pd
import psutil
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import FIT_DATA, dmd_model

from stackguide.analysis.campaign import CHUNK_RUNS, chunk_jobs
from stackguide.analysis.jobs import Job
from stackguide.sim.follower import FollowerCost
from stages import run_stage, stage_argv

TIMES = ["build_seconds", "planning_ms_median", "planning_ms_p95", "planning_ms_max"]
STARTS = CHUNK_RUNS + 3  # two chunks per planner: one full, one of 3 runs


@settings(max_examples=40, deadline=None)
@given(planners=st.lists(st.sampled_from(["a", "b", "c"]), min_size=1, max_size=90),
       seeds=st.lists(st.sampled_from([None, 0, 1]), min_size=90, max_size=90),
       sizes=st.lists(st.sampled_from([1, 3]), min_size=90, max_size=90))
def test_the_chunks_cover_every_job_once_in_order_one_planner_each(planners, seeds, sizes):
    jobs = [Job(p, s, k, (0.0, 0.0, 0.0), (1.0, 1.0, 0.0), "nominal", FollowerCost(), 0.0, 0,
                150, n) for k, (p, s, n) in enumerate(zip(planners, seeds, sizes, strict=False))]
    chunks = chunk_jobs(jobs)
    seen = np.concatenate([idx for _, _, idx in chunks])
    assert sorted(seen) == list(range(len(jobs)))
    for key, chunk, idx in chunks:
        assert 1 <= len(chunk) <= CHUNK_RUNS and list(np.diff(idx) > 0) == [True] * (len(idx) - 1)
        assert all((j.planner, j.model_seed, j.followers) == key for j in chunk)
        assert [jobs[k] for k in idx] == chunk
    # every chunk but a group's last is full: how they are cut depends on the jobs alone
    by_key: dict = {}
    for key, chunk, _ in chunks:
        by_key.setdefault(key, []).append(len(chunk))
    assert all(all(n == CHUNK_RUNS for n in sizes[:-1]) for sizes in by_key.values())


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study_models")
    dmd_model().save(root / "dmd" / "n500" / "s0", meta={"note": "test"}, **FIT_DATA)
    return root


def overrides(models_dir, out) -> list[str]:
    """A small random-start study: DMD and the exact baseline, two chunks each, short runs."""
    return ["~planners.koopman", "~planners.nn", "~planners.edmdc", "spread.seeds=[]",
            "spread.starts=0", f"starts.count={STARTS}", "guidance.max_steps=6",
            "planners.dmd.solver.jit=false", "planners.model_based.solver.jit=false",
            f"models.dir={models_dir}", "models.n=500", "models.seed=0", f"out={out}"]


def rows(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "results.csv").drop(columns=TIMES)


def trajectories(out: Path) -> dict:
    with np.load(out / "trajectories.npz") as z:
        return {k: z[k] for k in z.files}


def assert_same_study(out: Path, ref: Path) -> None:
    pd.testing.assert_frame_equal(rows(out), rows(ref))
    got, want = trajectories(out), trajectories(ref)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k])


@pytest.fixture(scope="module")
def reference(models_dir, tmp_path_factory) -> Path:
    """The study on one local worker, in the stage's own process."""
    cwd = tmp_path_factory.mktemp("reference")
    out = cwd / "ref"
    res = run_stage("random_starts", *overrides(models_dir, out), "workers=1", cwd=cwd)
    assert res.returncode == 0, res.stderr
    assert len(pd.read_csv(out / "results.csv")) == 2 * STARTS
    assert not Path(f"{out}.partial").exists()
    return out


@pytest.mark.slow
def test_a_dask_cluster_finds_what_local_workers_find(reference, models_dir, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        res = run_stage("random_starts", *overrides(models_dir, out), "backend=dask",
                        f"scheduler={cluster.scheduler_address}", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
    assert_same_study(out, reference)


def test_a_scheduler_nobody_runs_stops_the_study_on_one_line(models_dir, tmp_path):
    out = tmp_path / "none"
    res = forkserver.run([*stage_argv("random_starts"), *overrides(models_dir, out),
                          "backend=dask", "scheduler=tcp://127.0.0.1:9"], capture_output=True,
                         text=True, cwd=tmp_path, timeout=120,
                         env=os.environ | {"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "scheduler='tcp://127.0.0.1:9': no Dask scheduler answers" in \
        lines[0], res.stderr
    assert not out.exists() and not Path(f"{out}.partial").exists()


def start_study(models_dir, out, workers) -> subprocess.Popen:
    return subprocess.Popen([*stage_argv("random_starts"), *overrides(models_dir, out),
                             f"workers={workers}"], cwd=out.parent, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def loky_workers(proc: subprocess.Popen) -> list[psutil.Process]:
    """The joblib (loky) worker processes under the study process ``proc``."""
    found = []
    for p in psutil.Process(proc.pid).children(recursive=True):
        with contextlib.suppress(psutil.NoSuchProcess):  # one may end while listed
            if "LokyProcess" in " ".join(p.cmdline()):
                found.append(p)
    return found


def wait_for(condition, seconds: float, what: str) -> None:
    end = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > end:
            pytest.fail(f"{what} within {seconds} s")
        time.sleep(0.1)


@pytest.mark.slow
def test_a_killed_study_resumes_where_it_stopped_on_two_workers(reference, models_dir,
                                                                tmp_path):
    """Killed on one worker, resumed on two: the rows of one uninterrupted worker."""
    out = tmp_path / "killed"
    partial = Path(f"{out}.partial")
    proc = start_study(models_dir, out, 1)
    wait_for(lambda: len(list(partial.glob("chunk-*.pkl"))) >= 1, 120, "a first chunk kept")
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    kept = len(list(partial.glob("chunk-*.pkl")))
    assert 1 <= kept and not out.exists()
    res = run_stage("random_starts", *overrides(models_dir, out), "workers=2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"resuming, {kept} of 4 chunks already run" in res.stderr
    assert not partial.exists()
    assert_same_study(out, reference)


@pytest.mark.slow
def test_local_workers_die_with_the_study(models_dir, tmp_path):
    out = tmp_path / "orphans"
    proc = start_study(models_dir, out, 2)
    wait_for(lambda: len(loky_workers(proc)) >= 2, 120, "two worker processes")
    pids = [p.pid for p in loky_workers(proc)]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(30)
    wait_for(lambda: not alive(pids), 15, f"the workers {pids} gone")


@pytest.mark.slow
def test_the_calibrate_stages_workers_die_with_it(models_dir, tmp_path):
    """The other stage that runs closed loops on local workers: killed with SIGKILL as soon as
    its two workers exist (before either has had its first chunk), both go too."""
    out = tmp_path / "bounds"
    proc = subprocess.Popen([*stage_argv("calibrate"), "planner=dmd",
                             f"model.path={models_dir / 'dmd' / 'n500' / 's0'}",
                             "calibration.runs=40", "coverage.runs=40", "workers=2",
                             f"out={out}"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    wait_for(lambda: len(loky_workers(proc)) >= 2, 120, "two worker processes")
    pids = [p.pid for p in loky_workers(proc)]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(30)
    wait_for(lambda: not alive(pids), 15, f"the workers {pids} gone")
    assert not out.exists()


def alive(pids: list[int]) -> list[int]:
    """The processes of ``pids`` still running (a zombie is not)."""
    running = []
    for pid in pids:
        with contextlib.suppress(psutil.NoSuchProcess):
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                running.append(pid)
    return running


def test_a_folder_not_ours_where_the_study_keeps_its_runs_stops_it(models_dir, tmp_path):
    out = tmp_path / "mine"
    partial = Path(f"{out}.partial")
    partial.mkdir()
    (partial / "notes.txt").write_text("mine")
    res = run_stage("random_starts", *overrides(models_dir, out), "workers=1", cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{partial}: a folder this study did not write" in lines[0], \
        res.stderr
    assert (partial / "notes.txt").read_text() == "mine" and not out.exists()


@pytest.mark.slow
def test_a_worker_that_dies_ends_the_study_on_one_line(models_dir, tmp_path):
    """A worker killed mid-study (as the kernel's OOM killer or a crash in C code would end
    it): joblib raised TerminatedWorkerError with a traceback; now one line naming the key,
    exit 2, no study written (a rerun resumes from the chunks that finished, as
    test_a_killed_study_resumes_where_it_stopped_on_two_workers checks)."""
    out = tmp_path / "died"
    proc = start_study(models_dir, out, 2)
    wait_for(lambda: len(loky_workers(proc)) >= 2, 120, "two worker processes")
    loky_workers(proc)[0].send_signal(signal.SIGKILL)
    _, stderr = proc.communicate(timeout=120)
    lines = stderr.strip().splitlines()
    assert proc.returncode == 2 and "Traceback" not in stderr, stderr
    assert lines[-1].startswith("error: random_starts: workers=2: a worker process died "
                                "(exit codes {SIGKILL(-9)}); the chunks that finished are "
                                "kept, a rerun runs the others"), stderr
    assert not out.exists()
