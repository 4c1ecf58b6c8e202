"""Many guidance runs at once: the beyond-the-paper studies (random starts, the follower without
guidance, robustness to a perturbed or noisily observed follower), run.

A study (``analysis.study_config``) is a list of jobs (``analysis.jobs``), each one closed-loop
run of ``guidance.guide``. Jobs of the same planner and model share one built planner; they are
split over ``workers`` processes (joblib), each building its planners once. Every run gives one
row of numbers (``analysis.study_rows``) and its trajectories for the figures. A run that
raises (or whose planner cannot be built) becomes a row with reason and failure ``error`` and
its ``error_message``; the study goes on.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from collections import defaultdict

import numpy as np
from tqdm.auto import tqdm

from stackguide.analysis.jobs import Job
from stackguide.analysis.observation import noisy_observation
from stackguide.analysis.study_config import NO_LEADER, StudyConfig, model_path
from stackguide.analysis.study_rows import ERROR, error_row, one_line, result_row
from stackguide.control.config import GuidanceConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import Planner
from stackguide.control.problem import LeaderSpec
from stackguide.sim.world import World, heading_state

log = logging.getLogger(__name__)


def run_jobs(cfg: StudyConfig, jobs: list[Job], progress: bool = True) -> list[dict]:
    """Run the jobs on cfg.workers processes; one result dict per job, in the jobs' order,
    with the summary numbers, the labels, and the trajectories ``xl``, ``xf`` (K+1, 4). A job
    that raised is an error row (``error_row``), logged here as a warning."""
    from joblib import Parallel, delayed

    groups: dict[tuple, list[int]] = defaultdict(list)
    for k, job in enumerate(jobs):
        groups[(job.planner, job.model_seed)].append(k)
    chunks = []
    for key, idx in groups.items():
        for part in np.array_split(np.asarray(idx), min(cfg.workers, len(idx))):
            chunks.append((key, [jobs[k] for k in part], part))
    results: list[dict | None] = [None] * len(jobs)
    parallel = Parallel(n_jobs=cfg.workers, return_as="generator_unordered")
    bar = tqdm(total=len(jobs), desc=cfg.name, disable=not progress)
    for part, rows in parallel(delayed(_run_chunk)(cfg, key, chunk, part)
                               for key, chunk, part in chunks):
        for k, row in zip(part, rows, strict=True):
            results[k] = row
            if row["failure"] == ERROR:
                log.warning("%s: run %s, model seed %s, start %d, condition %s failed: %s",
                            cfg.name, row["planner"], row["model_seed"], row["start"],
                            row["condition"], row["error_message"])
        bar.update(len(rows))
    bar.close()
    return results


def _run_chunk(cfg: StudyConfig, key: tuple, chunk: list[Job],
               part: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    """Build the chunk's planner once and run its jobs (in a worker process); a job that
    raises, or every job when the planner cannot be built, gives an error row."""
    world, leader = cfg.world, cfg.leader
    name, seed = key
    start = time.perf_counter()
    try:
        planner, problem = _build_planner(cfg, name, seed, world, leader), None
    except Exception as err:  # not KeyboardInterrupt, SystemExit or Terminated
        planner, problem = None, f"building planner {name}: {one_line(err)}"
    build = time.perf_counter() - start
    rows = []
    for job in chunk:
        if planner is None:
            row = error_row(job, problem, build)
        else:
            try:
                row = _run_job(job, planner, world, leader, cfg.guidance, build)
            except Exception as err:
                row = error_row(job, one_line(err), build)
        rows.append(row)
    return part, rows


def _build_planner(cfg: StudyConfig, name: str, seed: int | None, world: World,
                   leader: LeaderSpec) -> Planner:
    from stackguide import models
    from stackguide.control.planners import FixedControls, make_planner

    if name == NO_LEADER:
        return FixedControls(world, (0.0, 0.0), leader.horizon)
    pcfg = cfg.planners[name]
    model = models.load(model_path(cfg, pcfg, seed)) if pcfg.kind == "learned" else None
    return make_planner(pcfg, world, leader, cfg.follower, model,
                        cfg.models.margins(pcfg, leader))


def _run_job(job: Job, planner: Planner, world: World, leader: LeaderSpec,
             guidance: GuidanceConfig, build: float) -> dict:
    """One closed-loop run: its numbers, labels, failure kind and trajectories. A follower
    alone (``NO_LEADER``) has no leader to keep ``world.separation`` from: she stands aside."""
    if job.planner == NO_LEADER:
        world = dataclasses.replace(world, separation=0.0)
    observe = None
    if job.noise > 0:
        observe = functools.partial(noisy_observation, world=world, std=job.noise,
                                    rng=np.random.default_rng(job.noise_seed))
    run = guide(planner, world, heading_state(*job.leader0), heading_state(*job.follower0),
                TrueFollower(job.cost, world), observe=observe,
                max_steps=guidance.max_steps, reach_radius=guidance.reach_radius)
    return result_row(job, run, world, leader, build)
