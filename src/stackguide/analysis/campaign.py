"""Many guidance runs at once: the beyond-the-paper studies (random starts, the follower without
guidance, robustness to a perturbed or noisily observed follower), run.

A study (``analysis.study_config``) is a list of jobs (``analysis.jobs``), each one closed-loop
run of ``guidance.guide``. Jobs of the same planner and model are cut into chunks of at most
``CHUNK_RUNS`` runs in job order, each chunk building its planner once; the cut depends on the
jobs alone, never on the workers or the backend, so the results do not either (a casadi
planner's solver memory is carried from one run of a chunk to the next and changes its later
runs: in the full study up to 150 more fallback solves in one run, and one outcome).
The chunks run through joblib: on ``workers`` local processes (``backend: local``)
or on the workers of a Dask cluster (``backend: dask``, ``scheduler``: its address). Every run
gives one row of numbers (``analysis.study_rows``) and its trajectories for the figures. A run
that raises (or whose planner cannot be built) becomes a row with reason and failure ``error``
and its ``error_message``; the study goes on. Chunks already run (``done``) are not run again,
and each chunk is handed to ``finished`` as it ends (the study stage keeps them on disk, so a
killed study resumes).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import time
from collections import defaultdict
from collections.abc import Callable, Iterator

import numpy as np
from tqdm.auto import tqdm

from stackguide.analysis.jobs import Job, follower_states
from stackguide.analysis.observation import noisy_observation
from stackguide.analysis.study_config import NO_LEADER, StudyConfig, model_path
from stackguide.analysis.study_rows import ERROR, error_row, one_line, result_row
from stackguide.base.errors import StageError, worker_deaths
from stackguide.base.workers import local_workers
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import Planner
from stackguide.control.problem import LeaderSpec
from stackguide.sim.world import World, heading_state

log = logging.getLogger(__name__)


CHUNK_RUNS = 20  # runs of one planner and model seed per chunk (one planner build each)


def chunk_jobs(jobs: list[Job]) -> list[tuple[tuple, list[Job], np.ndarray]]:
    """The chunks of a study: per (planner, model seed, group size), in order of first
    appearance, runs of at most ``CHUNK_RUNS`` consecutive jobs; each (key, jobs, their
    indices (n,))."""
    groups: dict[tuple, list[int]] = defaultdict(list)
    for k, job in enumerate(jobs):
        groups[(job.planner, job.model_seed, job.followers)].append(k)
    return [(key, [jobs[k] for k in idx[s:s + CHUNK_RUNS]], np.asarray(idx[s:s + CHUNK_RUNS]))
            for key, idx in groups.items() for s in range(0, len(idx), CHUNK_RUNS)]


def run_jobs(cfg: StudyConfig, jobs: list[Job], progress: bool = True,
             done: dict[int, list[dict]] | None = None,
             finished: Callable[[int, list[dict]], None] | None = None) -> list[dict]:
    """Run the jobs' chunks (``chunk_jobs``) on cfg.backend; one result dict per job, in the
    jobs' order, with the summary numbers, the labels, and the trajectories ``xl``, ``xf``
    (K+1, 4). ``done``: chunk index -> its rows from an earlier attempt, not run again;
    ``finished(index, rows)`` is called in this process as each chunk ends. A job that raised
    is an error row (``error_row``), logged here as a warning."""
    from joblib import Parallel, delayed

    chunks = chunk_jobs(jobs)
    done = done or {}
    results: list[dict | None] = [None] * len(jobs)
    for i, rows in done.items():
        for k, row in zip(chunks[i][2], rows, strict=True):
            results[k] = row
    todo = [i for i in range(len(chunks)) if i not in done]
    with _backend(cfg):
        bar = tqdm(total=len(jobs), initial=len(jobs) - sum(len(chunks[i][1]) for i in todo),
                   desc=cfg.name, disable=not progress)
        parallel = Parallel(n_jobs=cfg.workers if cfg.backend == "local" else -1,
                            return_as="generator_unordered")
        kept = ("the chunks that finished are kept, a rerun runs the others"
                if finished is not None else "no study was written")
        with contextlib.closing(bar), worker_deaths("workers", cfg.workers, kept):
            for i, rows in parallel(delayed(_run_chunk)(cfg, chunks[i][0], chunks[i][1], i)
                                    for i in todo):
                for k, row in zip(chunks[i][2], rows, strict=True):
                    results[k] = row
                    if row["failure"] == ERROR:
                        log.warning("%s: run %s, model seed %s, start %d, condition %s "
                                    "failed: %s", cfg.name, row["planner"], row["model_seed"],
                                    row["start"], row["condition"], row["error_message"])
                if finished is not None:
                    finished(i, rows)
                bar.update(len(rows))
    return results


@contextlib.contextmanager
def _backend(cfg: StudyConfig) -> Iterator[None]:
    """joblib's backend for the study: local loky processes that die with this one
    (``base.workers.local_workers``), or the Dask cluster at ``cfg.scheduler`` through a
    ``distributed.Client`` (a StageError naming the key when it cannot be reached within
    Dask's connect timeout, ``distributed.comm.timeouts.connect``)."""
    if cfg.backend == "local":
        with local_workers():
            yield
        return
    import dask
    import joblib
    from distributed import Client

    try:
        client = Client(cfg.scheduler)
    except (OSError, TimeoutError) as err:
        wait = dask.config.get("distributed.comm.timeouts.connect")
        raise StageError(f"scheduler={cfg.scheduler!r}: no Dask scheduler answers there "
                         f"within {wait} ({one_line(err)})") from err
    try:
        with joblib.parallel_config(backend="dask"):
            yield
    finally:
        client.close()


def _run_chunk(cfg: StudyConfig, key: tuple, chunk: list[Job], index: int
               ) -> tuple[int, list[dict]]:
    """Build the chunk's planner once and run its jobs (in a worker process, or in the
    stage's own with workers: 1); a job that raises, or every job when the planner cannot be
    built, gives an error row. Returns (index, rows)."""
    world, leader = cfg.world, cfg.leader
    name, seed, followers = key
    start = time.perf_counter()
    try:
        planner, problem = _build_planner(cfg, name, seed, followers, world, leader), None
    except Exception as err:  # not KeyboardInterrupt, SystemExit or Terminated
        planner, problem = None, f"building planner {name}: {one_line(err)}"
    build = time.perf_counter() - start
    rows = []
    for job in chunk:
        if planner is None:
            row = error_row(job, problem, build)
        else:
            try:
                row = _run_job(job, planner, world, leader, cfg.guidance.reach_radius, build)
            except Exception as err:
                row = error_row(job, one_line(err), build)
        rows.append(row)
    return index, rows


def _build_planner(cfg: StudyConfig, name: str, seed: int | None, followers: int,
                   world: World, leader: LeaderSpec) -> Planner:
    """The planner of a chunk: ``name`` with the model of ``seed``, for a group when
    ``followers`` >= 2."""
    from stackguide import models
    from stackguide.control.planners import FixedControls, make_planner

    if name == NO_LEADER:
        return FixedControls(world, (0.0, 0.0), leader.horizon)
    pcfg = cfg.planners[name]
    model = models.load(model_path(cfg, pcfg, seed)) if pcfg.kind == "learned" else None
    return make_planner(pcfg, world, leader, cfg.follower, model,
                        cfg.models.margins(pcfg, leader),
                        group=cfg.group if followers > 1 else None)


def _run_job(job: Job, planner: Planner, world: World, leader: LeaderSpec,
             reach_radius: float, build: float) -> dict:
    """One closed-loop run: its numbers, labels, failure kind and trajectories. A follower
    alone (``NO_LEADER``) has no leader to keep ``world.separation`` from: she stands aside."""
    if job.planner == NO_LEADER:
        world = dataclasses.replace(world, separation=0.0)
    observe = None
    if job.noise > 0:
        observe = functools.partial(noisy_observation, world=world, std=job.noise,
                                    rng=np.random.default_rng(job.noise_seed))
    run = guide(planner, world, heading_state(*job.leader0), follower_states(job),
                TrueFollower(job.cost, world), observe=observe,
                max_steps=job.max_steps, reach_radius=reach_radius)
    return result_row(job, run, world, leader, build)
