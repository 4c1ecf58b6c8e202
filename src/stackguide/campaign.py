"""Many guidance runs at once: the beyond-the-paper studies (random starts, the follower without
guidance, robustness to a perturbed or noisily observed follower).

A study is a list of :class:`Job` s, each one closed-loop run of ``guidance.guide``. Jobs of the
same planner and model share one built planner; they are split over ``workers`` processes
(joblib), each building its planners once. Every run gives one row of numbers
(``guidance.summarize`` plus the job's labels) and its trajectories for the figures.
"""

from __future__ import annotations

import functools
import logging
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from stackguide.config import ConfigError, FollowerConfig, WorldConfig, check_output_dir, require
from stackguide.follower import FollowerCost
from stackguide.guidance import TrueFollower, guide, summarize
from stackguide.planners.config import GuidanceConfig, LeaderConfig, PlannerConfig
from stackguide.study import perturbed_cost, sample_start_pairs, without_leader
from stackguide.world import World, heading_state

log = logging.getLogger(__name__)

NO_LEADER = "none"  # the planner name of runs without guidance: the leader stands still


@dataclass
class StartsConfig:
    """Random start pairs (``stackguide.study.sample_start_pairs``)."""

    count: int = 100
    seed: int = 0
    leader_radius: float = 2.0
    min_goal_distance: float = 2.0


@dataclass
class SpreadConfig:
    """Learned planners also run with the models of these seeds on the first ``starts``."""

    seeds: list[int] = field(default_factory=list)
    starts: int = 0


@dataclass
class ConditionConfig:
    """How the true follower differs from the nominal one in a run.

    ``weight_range`` [lo, hi]: each of Q1, Q2, Q3 and R scaled by a factor drawn uniformly in
    it per run (empty: nominal weights); ``noise``: std of Gaussian noise on the position the
    leader observes (workspace units), drawn conditioned on a valid position (she knows he
    cannot be inside an obstacle: draws are repeated, up to 100 times, until valid);
    ``alone``: the follower without the leader's terms in
    his cost and a leader standing still (no guidance).
    """

    name: str = "nominal"
    weight_range: list[float] = field(default_factory=list)
    noise: float = 0.0
    alone: bool = False


@dataclass
class ModelsConfig:
    dir: str = "models"
    n: int = 10000
    seed: int = 0


@dataclass
class StudyConfig:
    """A study stage (conf/random_starts.yaml, no_guidance.yaml, robustness.yaml)."""

    name: str = "random_starts"
    world: WorldConfig = field(default_factory=WorldConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    leader: LeaderConfig = field(default_factory=LeaderConfig)
    planners: dict[str, PlannerConfig] = field(default_factory=dict)
    starts: StartsConfig = field(default_factory=StartsConfig)
    spread: SpreadConfig = field(default_factory=SpreadConfig)
    conditions: list[ConditionConfig] = field(default_factory=lambda: [ConditionConfig()])
    models: ModelsConfig = field(default_factory=ModelsConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    seed: int = 0  # of the per-run weight perturbations and observation noise
    workers: int = 2
    out: str = "runs/study"  # a folder written as a whole; its marker names the study's name

    def validate(self) -> None:
        self.world.build()
        self.follower.build()
        self.leader.build()
        self.guidance.validate()
        require(self.starts.count >= 1, "starts.count", self.starts.count, "at least 1")
        require(self.starts.leader_radius > 0, "starts.leader_radius", self.starts.leader_radius,
                "a positive distance")
        require(self.spread.starts <= self.starts.count, "spread.starts", self.spread.starts,
                f"at most starts.count={self.starts.count}")
        require(self.workers >= 1, "workers", self.workers, "at least 1")
        require(bool(self.conditions), "conditions", self.conditions, "at least one condition")
        alone = any(c.alone for c in self.conditions)
        require(bool(self.planners) or alone, "planners", dict(self.planners),
                "at least one planner (or a condition with alone: true)")
        for name, planner in self.planners.items():
            planner.validate(f"planners.{name}")
            if planner.kind == "learned":
                for seed in {self.models.seed, *self.spread.seeds}:
                    path = model_path(self, planner, seed)
                    if not (path / "model.json").is_file():
                        raise ConfigError(f"models.dir={self.models.dir!r}: no model at {path} "
                                          f"for planner {name}; train it first")
        for i, c in enumerate(self.conditions):
            key = f"conditions[{i}]"
            require(c.noise >= 0, f"{key}.noise", c.noise, "a standard deviation >= 0")
            if c.weight_range:
                require(len(c.weight_range) == 2 and 0 < c.weight_range[0] <= c.weight_range[1],
                        f"{key}.weight_range", list(c.weight_range), "[lo, hi] with 0 < lo <= hi")
        require(bool(self.name), "name", self.name, "the study's name (its outputs carry it)")
        check_output_dir(self.out, "out", self.name)


def model_path(cfg: StudyConfig, planner: PlannerConfig, seed: int) -> Path:
    return Path(cfg.models.dir) / planner.learner / f"n{cfg.models.n}" / f"s{seed}"


@dataclass(frozen=True)
class Job:
    """One closed-loop run: planner (a key of the study's planners, or NO_LEADER), the model
    seed of a learned planner, the start pair ([x, y, theta] each), the condition and the
    follower cost and observation noise it implies, and the seed of that noise."""

    planner: str
    model_seed: int | None
    start: int
    leader0: tuple[float, float, float]
    follower0: tuple[float, float, float]
    condition: str
    cost: FollowerCost
    noise: float
    noise_seed: int


def make_jobs(cfg: StudyConfig) -> list[Job]:
    """Every run of the study, in a fixed order (so results do not depend on the workers)."""
    world = cfg.world.build()
    nominal = cfg.follower.build()
    leaders, followers = sample_start_pairs(world, cfg.starts.count, cfg.starts.seed,
                                            cfg.starts.leader_radius,
                                            cfg.starts.min_goal_distance)
    rng = np.random.default_rng([cfg.seed, 5])
    jobs = []
    for c in cfg.conditions:
        runs = [(NO_LEADER, None, i) for i in range(cfg.starts.count)] if c.alone else []
        for name, planner in ([] if c.alone else cfg.planners.items()):
            learned = planner.kind == "learned"
            runs += [(name, cfg.models.seed if learned else None, i)
                     for i in range(cfg.starts.count)]
            if learned and c.name == cfg.conditions[0].name:
                runs += [(name, s, i) for s in cfg.spread.seeds for i in range(cfg.spread.starts)]
        for name, seed, i in runs:
            cost = without_leader(nominal) if c.alone else nominal
            if c.weight_range:
                cost = perturbed_cost(cost, rng, *c.weight_range)
            jobs.append(Job(name, seed, i, tuple(leaders[i]), tuple(followers[i]), c.name, cost,
                            float(c.noise), int(rng.integers(2**31))))
    return jobs


def run_jobs(cfg: StudyConfig, jobs: list[Job], progress: bool = True) -> list[dict]:
    """Run the jobs on cfg.workers processes; one result dict per job, in the jobs' order,
    with the summary numbers, the labels, and the trajectories ``xl``, ``xf`` (K+1, 4)."""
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
        bar.update(len(rows))
    bar.close()
    return results


def _run_chunk(cfg: StudyConfig, key: tuple, chunk: list[Job], part):
    """Build the chunk's planner once and run its jobs (in a worker process)."""
    from stackguide import models
    from stackguide.planners import FixedControls, make_planner

    world, leader = cfg.world.build(), cfg.leader.build()
    name, seed = key
    start = time.perf_counter()
    if name == NO_LEADER:
        planner = FixedControls(world, (0.0, 0.0), leader.horizon)
    else:
        pcfg = cfg.planners[name]
        model = models.load(model_path(cfg, pcfg, seed)) if pcfg.kind == "learned" else None
        planner = make_planner(pcfg, world, leader, cfg.follower.build(), model)
    build = time.perf_counter() - start
    rows = []
    for job in chunk:
        observe = None
        if job.noise > 0:
            observe = functools.partial(noisy_observation, world=world, std=job.noise,
                                        rng=np.random.default_rng(job.noise_seed))
        run = guide(planner, world, heading_state(*job.leader0), heading_state(*job.follower0),
                    TrueFollower(job.cost, world), observe=observe,
                    max_steps=cfg.guidance.max_steps, reach_radius=cfg.guidance.reach_radius)
        row = summarize(run, world, leader)
        row.update(planner=job.planner, model_seed=-1 if job.model_seed is None else
                   job.model_seed, start=job.start, condition=job.condition,
                   collision=row["reason"] in ("collision_leader", "collision_follower"),
                   build_seconds=build, xl=run.xl, xf=run.xf)
        rows.append(row)
    return part, rows


def noisy_observation(x: np.ndarray, world: World, std: float, rng: np.random.Generator,
                      tries: int = 100) -> np.ndarray:
    """The follower's state (4,) with N(0, std^2) noise on its position, conditioned on a valid
    position (rejection sampling; the true state if no draw in ``tries`` is valid)."""
    for _ in range(tries):
        seen = x.copy()
        seen[:2] = x[:2] + std * rng.standard_normal(2)
        if world.is_valid(seen[:2]):
            return seen
    return x


def summarize_runs(rows: list[dict]) -> list[dict]:
    """Per (condition, planner, model seed): runs, successes, success rate with its Wilson 95%
    interval, collisions of each robot, other failures, and medians of the successful runs."""
    from stackguide.study import wilson_interval

    cells: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        cells[(r["condition"], r["planner"], r["model_seed"])].append(r)
    out = []
    for (condition, planner, seed), rs in cells.items():
        reasons = [r["reason"] for r in rs]
        wins = [r for r in rs if r["success"]]
        lo, hi = wilson_interval(len(wins), len(rs))
        out.append({
            "condition": condition, "planner": planner, "model_seed": seed, "runs": len(rs),
            "successes": len(wins), "success_rate": len(wins) / len(rs),
            "success_lo": lo, "success_hi": hi,
            "collision_leader": reasons.count("collision_leader"),
            "collision_follower": reasons.count("collision_follower"),
            "follower_infeasible": reasons.count("follower_infeasible"),
            "max_steps": reasons.count("max_steps"),
            "median_steps_success": float(np.median([r["steps"] for r in wins])) if wins
            else float("nan"),
            "median_control_cost_success": float(np.median([r["control_cost"] for r in wins]))
            if wins else float("nan"),
            "planning_ms_median": float(np.median([r["planning_ms_median"] for r in rs])),
            "failed_solves": int(sum(r["failed_solves"] for r in rs)),
        })
    return out


def run_stage(cfg: StudyConfig) -> None:
    """The body of the study stages: run every job, write ``<out>/`` as a whole (results.csv
    one row per run, summary.csv / summary.json per cell, trajectories.npz padded with NaN),
    track one MLflow run (experiment ``study``) with each cell's success rate."""
    import json
    from dataclasses import asdict, is_dataclass

    import mlflow
    import pandas as pd

    from stackguide.io import atomic_dir, save_npz
    from stackguide.tracking import flatten, tracked_run

    jobs = make_jobs(cfg)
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
        rows = run_jobs(cfg, jobs)
        seconds = time.perf_counter() - start
        summary = summarize_runs(rows)
        table = pd.DataFrame([{k: v for k, v in r.items() if k not in ("xl", "xf")}
                              for r in rows])
        steps = max(len(r["xl"]) for r in rows)
        xl = np.full((len(rows), steps, 4), np.nan)
        xf = np.full((len(rows), steps, 4), np.nan)
        for k, r in enumerate(rows):
            xl[k, :len(r["xl"])], xf[k, :len(r["xf"])] = r["xl"], r["xf"]
        with atomic_dir(out, stage=cfg.name) as tmp:
            table.to_csv(tmp / "results.csv", index=False, float_format="%.6g")
            pd.DataFrame(summary).to_csv(tmp / "summary.csv", index=False, float_format="%.6g")
            (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
            save_npz(tmp / "trajectories.npz", {"xl": xl, "xf": xf,
                                                "steps": table["steps"].to_numpy()})
        mlflow.log_metrics({"study_seconds": seconds, "runs": len(rows)} | {
            f"success_rate.{s['condition']}.{s['planner']}.s{s['model_seed']}": s["success_rate"]
            for s in summary})
        mlflow.log_artifacts(str(out), artifact_path=cfg.name)
    for s in summary:
        log.info("%s %s seed %s: %d/%d reached [%.2f, %.2f], collisions %d/%d", s["condition"],
                 s["planner"], s["model_seed"], s["successes"], s["runs"], s["success_lo"],
                 s["success_hi"], s["collision_leader"], s["collision_follower"])
    log.info("%s: %d runs in %.0f s -> %s", cfg.name, len(rows), seconds, out)
