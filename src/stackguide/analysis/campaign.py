"""Many guidance runs at once: the beyond-the-paper studies (random starts, the follower without
guidance, robustness to a perturbed or noisily observed follower).

A study is a list of :class:`Job` s, each one closed-loop run of ``guidance.guide``. Jobs of the
same planner and model share one built planner; they are split over ``workers`` processes
(joblib), each building its planners once. Every run gives one row of numbers
(``guidance.summarize``, ``guidance.classify_run`` and the job's labels) and its trajectories
for the figures.

Studies can be compared: every planner runs from the same start pairs (``starts.kind``: the
``hard`` set or the ``paper_like`` one, ``stackguide.analysis.sampling``) and, per
(condition, start), faces
the same follower: his perturbed weights and the seed of the observation noise are drawn from a
generator of (seed, condition name, start) alone (:func:`condition_rng`), so adding or removing
a planner changes no other planner's draws. A run that raises (or whose planner cannot be
built) becomes a row with reason and failure ``error`` and its ``error_message``; the study
goes on.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import logging
import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from stackguide.analysis.sampling import (
    perturbed_cost,
    sample_paper_like_pairs,
    sample_start_pairs,
    wilson_interval,
    without_leader,
)
from stackguide.base.errors import ConfigError, require, require_memory, require_name
from stackguide.base.io import check_output_dir
from stackguide.base.paths import model_folder
from stackguide.control.config import BoundsConfig, GuidanceConfig, PlannerConfig, check_model
from stackguide.control.guidance import (
    COLLISIONS,
    FAILURES,
    SUCCESS_RADII,
    GuidanceRun,
    TrueFollower,
    classify_run,
    guide,
    summarize,
)
from stackguide.control.planners import Planner
from stackguide.control.problem import LeaderSpec
from stackguide.data.config import box_diagonal, check_seed, check_world_length
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

log = logging.getLogger(__name__)

NO_LEADER = "none"  # the planner name of runs without guidance: the leader stands still
MAX_STARTS = 10000  # start pairs of a study (the full study has 100)
MAX_MODEL_N = 10**9
MAX_WORKERS = max(32, 4 * (os.cpu_count() or 1))  # processes of a study
WEIGHT_FACTORS = (1e-3, 1e3)  # the range a condition may scale the follower's weights in
START_KINDS = ("hard", "paper_like")
ERROR = "error"  # reason and failure of a run that raised


@dataclass
class StartsConfig:
    """Random start pairs (``stackguide.analysis.sampling``), ``count`` of them from ``seed``.

    ``kind: hard`` (``sample_start_pairs``): the leader uniform over the valid part of the disc
    of radius ``leader_radius`` around the follower, both headings uniform. ``kind: paper_like``
    (``sample_paper_like_pairs``): the leader at a distance ~ U[``leader_distance``] from him,
    her heading the bearing to the destination within +-``heading_offset_deg`` degrees, his
    uniform. Both: the follower uniform over valid positions at least ``min_goal_distance``
    from the destination (workspace units).
    """

    kind: str = "hard"
    count: int = 100
    seed: int = 0
    leader_radius: float = 2.0
    min_goal_distance: float = 2.0
    leader_distance: list[float] = field(default_factory=lambda: [0.6, 1.1])
    heading_offset_deg: float = 65.0

    def validate(self, world: World, key: str = "starts") -> None:
        require(self.kind in START_KINDS, f"{key}.kind", self.kind,
                f"one of {', '.join(START_KINDS)}")
        require(self.count >= 1, f"{key}.count", self.count, "at least 1")
        # a sampling round draws 4 x count candidate positions (2 float64 each), ~4 temporaries
        require_memory(4 * 4 * self.count * 2 * 8, f"{key}.count", self.count,
                       f"the sampling rounds of {self.count} starts")
        require(self.count <= MAX_STARTS, f"{key}.count", self.count,
                f"an integer in 1..{MAX_STARTS} (start pairs, each a run of every planner and "
                "condition)")
        check_seed(f"{key}.seed", self.seed)
        require(self.leader_radius > 0, f"{key}.leader_radius", self.leader_radius,
                "a positive distance")
        check_world_length(f"{key}.leader_radius", self.leader_radius, world, "a distance")
        corners = np.array([[a, b] for a in (world.lower, world.upper)
                            for b in (world.lower, world.upper)])
        far = float(world.distance_to_target(corners).max())
        require(0 <= self.min_goal_distance < far, f"{key}.min_goal_distance",
                self.min_goal_distance,
                f"a distance in [0, {far:.3g}) (the farthest point of the box from the "
                "destination)")
        d = list(self.leader_distance)
        require(len(d) == 2 and all(np.isfinite(d)) and 0 < d[0] <= d[1],
                f"{key}.leader_distance", d, "[lo, hi] with 0 < lo <= hi")
        diag = box_diagonal(world)
        require(d[1] <= diag, f"{key}.leader_distance", d,
                f"[lo, hi] with 0 < lo <= hi <= {diag:.4g} m (the diagonal of the box)")
        require(d[1] >= world.separation, f"{key}.leader_distance", d,
                f"[lo, hi] reaching world.separation={world.separation:g} m (the robots' least "
                "distance)")
        require(self.leader_radius >= world.separation, f"{key}.leader_radius",
                self.leader_radius, f"a radius of at least world.separation="
                f"{world.separation:g} m (the robots' least distance)")
        require(0 <= self.heading_offset_deg <= 180, f"{key}.heading_offset_deg",
                self.heading_offset_deg, "an angle in [0, 180] degrees")

    def sample(self, world: World, key: str = "starts") -> tuple[np.ndarray, np.ndarray]:
        """The start pairs: (leader (count, 3), follower (count, 3)) as [x, y, theta]; a
        ConfigError naming the key when the request cannot be met (bounded sampling)."""
        if self.kind == "paper_like":
            return sample_paper_like_pairs(world, self.count, self.seed,
                                           tuple(self.leader_distance), self.heading_offset_deg,
                                           self.min_goal_distance, key=key)
        require(self.kind == "hard", f"{key}.kind", self.kind, f"one of {', '.join(START_KINDS)}")
        return sample_start_pairs(world, self.count, self.seed, self.leader_radius,
                                  self.min_goal_distance, key=key)


@dataclass
class SpreadConfig:
    """Learned planners also run with the models of these seeds on the first ``starts``."""

    seeds: list[int] = field(default_factory=list)
    starts: int = 0

    def validate(self, count: int, model_seed: int, key: str = "spread") -> None:
        """``starts`` in 0..``count`` (the study's start pairs; 0: no spread runs, then with no
        seeds), at least 1 when there are seeds; the seeds distinct seeds other than the
        study's ``model_seed`` (whose runs every start has already)."""
        require(0 <= self.starts <= count, f"{key}.starts", self.starts,
                f"0..starts.count={count} (the first starts the spread runs on; 0: none)")
        seeds = list(self.seeds)
        for seed in seeds:
            check_seed(f"{key}.seeds", seed)
        require(len(set(seeds)) == len(seeds), f"{key}.seeds", seeds, "distinct seeds")
        require(model_seed not in seeds, f"{key}.seeds", seeds,
                f"seeds other than models.seed={model_seed} (its runs are the study's own)")
        require(self.starts >= 1 or not seeds, f"{key}.starts", self.starts,
                f"1..starts.count={count} for the spread.seeds={seeds} (0 runs none of them)")
        require(self.starts == 0 or bool(seeds), f"{key}.starts", self.starts,
                "0 without spread.seeds (there is no model seed to spread over)")


@dataclass
class ConditionConfig:
    """How the true follower differs from the nominal one in a run.

    ``weight_range`` [lo, hi]: each of Q1, Q2, Q3 and R scaled by a factor drawn uniformly in
    it per start, the same for every planner (empty: nominal weights); ``noise``: std of
    Gaussian noise on the position the leader observes (workspace units), drawn conditioned on
    a valid position (she knows he cannot be inside an obstacle: draws are repeated, up to 100
    times, until valid; a run that finds none ends as an error row, and a noise so large that
    fewer than 5% of draws around the destination are valid is refused before the study runs),
    from a seed per start shared by every planner; ``alone``: the
    follower without the leader's terms in his cost and a leader standing still (no guidance).
    ``name`` must be unique in the study (it keys the draws and the summary cells).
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
    # the calibrate stage's out: <bounds>/<learner>/bounds.json are the error radii a learned
    # lead planner keeps (those of its model seed 0 for every seed); "" for none
    bounds: str = ""

    def margins(self, planner: PlannerConfig, leader: LeaderSpec) -> np.ndarray | None:
        """A learned planner's radii (H,) [m] under the lead problem, or None."""
        if not self.bounds or planner.kind != "learned" or not leader.uses_lead:
            return None
        return BoundsConfig(str(Path(self.bounds) / planner.learner)).margins(
            planner, leader, "models.bounds")

    def validate(self, key: str = "models") -> None:
        require(1 <= self.n <= MAX_MODEL_N, f"{key}.n", self.n,
                f"a data size in 1..{MAX_MODEL_N} (the N of the models' folders n<N>)")
        check_seed(f"{key}.seed", self.seed)


@dataclass
class StudyConfig:
    """A study stage (conf/random_starts.yaml, no_guidance.yaml, robustness.yaml)."""

    name: str = "random_starts"
    world: World = field(default_factory=World)
    follower: FollowerCost = field(default_factory=FollowerCost)
    leader: LeaderSpec = field(default_factory=LeaderSpec)
    planners: dict[str, PlannerConfig] = field(default_factory=dict)
    starts: StartsConfig = field(default_factory=StartsConfig)
    spread: SpreadConfig = field(default_factory=SpreadConfig)
    conditions: list[ConditionConfig] = field(default_factory=lambda: [ConditionConfig()])
    models: ModelsConfig = field(default_factory=ModelsConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    seed: int = 0  # of the weight perturbations and observation noise per (condition, start)
    workers: int = 2
    out: str = "runs/study"  # a folder written as a whole; its marker names the study's name

    def validate(self) -> None:
        world = self.world
        world.check()
        self.follower.check()
        self.leader.check(world=world)
        self.starts.validate(world)
        self.guidance.validate(world=world, start_distance=(
            self.starts.min_goal_distance, "starts.min_goal_distance"))
        self.models.validate()
        require(self.spread.starts <= self.starts.count, "spread.starts", self.spread.starts,
                f"at most starts.count={self.starts.count}")
        self.spread.validate(self.starts.count, self.models.seed)
        check_seed("seed", self.seed)
        require(self.workers >= 1, "workers", self.workers, "at least 1")
        require(self.workers <= MAX_WORKERS, "workers", self.workers,
                f"an integer in 1..{MAX_WORKERS} (processes, each building its planners)")
        require(bool(self.conditions), "conditions", self.conditions, "at least one condition")
        names = [c.name for c in self.conditions]
        require(len(set(names)) == len(names), "conditions", names, "distinct condition names")
        alone = any(c.alone for c in self.conditions)
        require(bool(self.planners) or alone, "planners", dict(self.planners),
                "at least one planner (or a condition with alone: true)")
        for name, planner in self.planners.items():
            planner.validate(f"planners.{name}", leader=self.leader, world=self.world)
            self.models.margins(planner, self.leader)
            if planner.kind == "learned":
                for seed in {self.models.seed, *self.spread.seeds}:
                    path = model_path(self, planner, seed)
                    if not (path / "model.json").exists():
                        raise ConfigError(f"models.dir={self.models.dir!r}: no model at {path} "
                                          f"for planner {name}; train it first")
                    check_model(path, planner, world)
        for i, c in enumerate(self.conditions):
            key = f"conditions[{i}]"
            require(c.noise >= 0, f"{key}.noise", c.noise, "a standard deviation >= 0")
            if c.noise > 0:  # a hopeless noise level fails here, not after hours of runs
                rate = noise_acceptance(world, c.noise)
                require(rate >= NOISE_MIN_ACCEPTANCE, f"{key}.noise", c.noise,
                        f"a standard deviation whose draws around the destination are valid "
                        f"positions in at least {NOISE_MIN_ACCEPTANCE:.0%} of cases "
                        f"({rate:.1%} are)")
            if c.weight_range:
                require(len(c.weight_range) == 2 and 0 < c.weight_range[0] <= c.weight_range[1],
                        f"{key}.weight_range", list(c.weight_range), "[lo, hi] with 0 < lo <= hi")
                lo, hi = WEIGHT_FACTORS
                require(lo <= c.weight_range[0] and c.weight_range[1] <= hi,
                        f"{key}.weight_range", list(c.weight_range),
                        f"[lo, hi] with {lo:g} <= lo <= hi <= {hi:g} (factors of the weights)")
        require_name(self.name, "name")  # the study's outputs carry it
        check_output_dir(self.out, "out", self.name)


def model_path(cfg: StudyConfig, planner: PlannerConfig, seed: int) -> Path:
    """The folder of the model a learned planner of the study plans with."""
    return model_folder(cfg.models.dir, planner.learner, cfg.models.n, seed)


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


def condition_rng(seed: int, condition: str, start: int) -> np.random.Generator:
    """The generator of one (condition, start)'s draws (perturbed weights, then noise seed):
    seeded by the study's seed, a stable hash of the condition's name (sha256, not Python's
    salted ``hash``) and the start's index, so it does not depend on the planners, the order
    of the conditions or the other starts."""
    tag = int.from_bytes(hashlib.sha256(condition.encode()).digest()[:8], "little")
    return np.random.default_rng([seed, 5, tag, start])


def make_jobs(cfg: StudyConfig) -> list[Job]:
    """Every run of the study, in a fixed order (so results do not depend on the workers).

    Paired: every job of one (condition, start), whatever its planner or model seed, has the
    same start pair, follower cost and noise seed (``condition_rng``).
    """
    world = cfg.world
    nominal = cfg.follower
    leaders, followers = cfg.starts.sample(world)
    jobs = []
    for c in cfg.conditions:
        base = without_leader(nominal) if c.alone else nominal
        draws = []
        for i in range(cfg.starts.count):
            rng = condition_rng(cfg.seed, c.name, i)
            cost = perturbed_cost(base, rng, *c.weight_range) if c.weight_range else base
            draws.append((cost, int(rng.integers(2**31))))
        runs = [(NO_LEADER, None, i) for i in range(cfg.starts.count)] if c.alone else []
        for name, planner in ([] if c.alone else cfg.planners.items()):
            learned = planner.kind == "learned"
            runs += [(name, cfg.models.seed if learned else None, i)
                     for i in range(cfg.starts.count)]
            if learned and c.name == cfg.conditions[0].name:
                runs += [(name, s, i) for s in cfg.spread.seeds for i in range(cfg.spread.starts)]
        for name, seed, i in runs:
            cost, noise_seed = draws[i]
            jobs.append(Job(name, seed, i, tuple(leaders[i]), tuple(followers[i]), c.name, cost,
                            float(c.noise), noise_seed))
    return jobs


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


def result_row(job: Job, run: GuidanceRun, world: World, leader: LeaderSpec,
               build: float) -> dict:
    """The row of a finished run (one line of results.csv, plus its trajectories ``xl``,
    ``xf`` (K+1, 4)): ``summarize``'s numbers, the job's labels, ``collision``,
    ``build_seconds`` [s], ``classify_run``'s failure kind and radii, ``error_message`` ""."""
    row = summarize(run, world, leader) | _labels(job)
    row.update(collision=row["reason"] in COLLISIONS, build_seconds=build)
    row |= classify_run(run, world, leader, guided=job.planner != NO_LEADER)
    row.update(error_message="", xl=run.xl, xf=run.xf)
    return row


def _labels(job: Job) -> dict:
    return {"planner": job.planner,
            "model_seed": -1 if job.model_seed is None else job.model_seed,
            "start": job.start, "condition": job.condition}


def error_row(job: Job, message: str, build: float = float("nan")) -> dict:
    """The row of a run that raised: reason and failure ``error``, the one-line message, no
    success, NaN for every number (pandas fills the missing ones), the start states as its
    trajectories (1, 4) each."""
    row = {"success": False, "reason": ERROR, "steps": float("nan"), **_labels(job),
           "collision": False, "build_seconds": build, "failure": ERROR,
           "min_distance": float("nan")}
    row |= {f"success_r{r}": False for r in SUCCESS_RADII}
    row.update(error_message=message, xl=heading_state(*job.leader0)[None],
               xf=heading_state(*job.follower0)[None])
    return row


def one_line(err: BaseException, limit: int = 500) -> str:
    """'Type: message' on one line (whitespace runs collapsed), at most ``limit`` characters."""
    text = " ".join(f"{type(err).__name__}: {err}".split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


NOISE_TRIES = 100  # draws of one noisy observation before the run stops with an error
NOISE_MIN_ACCEPTANCE = 0.05  # of draws around the destination, checked before a study runs


def noisy_observation(x: np.ndarray, world: World, std: float, rng: np.random.Generator,
                      tries: int = NOISE_TRIES) -> np.ndarray:
    """The follower's state (4,) with N(0, std^2) noise on its position, conditioned on a valid
    position (rejection sampling). RuntimeError when no draw in ``tries`` is valid: the run
    ends as an error row saying so, never with the true state passed off as a noisy one."""
    for _ in range(tries):
        seen = x.copy()
        seen[:2] = x[:2] + std * rng.standard_normal(2)
        if world.is_valid(seen[:2]):
            return seen
    raise RuntimeError(f"no valid noisy observation of the follower at ({x[0]:.3f}, "
                       f"{x[1]:.3f}) in {tries} draws of noise std {std}")


def noise_acceptance(world: World, std: float, draws: int = 4000) -> float:
    """Fraction of N(0, std^2) draws around the destination (a valid position) that are valid
    positions: how often ``noisy_observation`` accepts a draw away from the walls (fixed seed,
    so the check gives the same answer every time)."""
    rng = np.random.default_rng(0)
    points = np.asarray(world.target) + std * rng.standard_normal((draws, 2))
    return float(np.mean(world.is_valid(points)))


def _median(values: list[float]) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def summarize_runs(rows: list[dict]) -> list[dict]:
    """Per (condition, planner, model seed): runs, successes, success rate with its Wilson 95%
    interval, collisions of each robot, other reasons, medians of the successful runs; the
    count of each failure kind of ``guidance.classify_run`` (``failure_<kind>``, errors
    included), the success rate within 0.5 and 1.0 (``success_rate_r<r>`` with its interval
    ``success_r<r>_lo/hi``) and the median ``min_distance``. Error rows count as runs that did
    not succeed; the medians and solver counts are over the other runs (NaN when none)."""
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        cells[(r["condition"], r["planner"], r["model_seed"])].append(r)
    out = []
    for (condition, planner, seed), rs in cells.items():
        reasons = [r["reason"] for r in rs]
        failures = [r["failure"] for r in rs]
        ran = [r for r in rs if r["failure"] != ERROR]
        wins = [r for r in rs if r["success"]]
        lo, hi = wilson_interval(len(wins), len(rs))
        cell = {
            "condition": condition, "planner": planner, "model_seed": seed, "runs": len(rs),
            "successes": len(wins), "success_rate": len(wins) / len(rs),
            "success_lo": lo, "success_hi": hi,
            "collision_leader": reasons.count("collision_leader"),
            "collision_follower": reasons.count("collision_follower"),
            "separation": reasons.count("separation"),
            "follower_infeasible": reasons.count("follower_infeasible"),
            "max_steps": reasons.count("max_steps"),
            "median_steps_success": _median([r["steps"] for r in wins]),
            "median_control_cost_success": _median([r["control_cost"] for r in wins]),
            "planning_ms_median": _median([r["planning_ms_median"] for r in ran]),
            "failed_solves": int(sum(r["failed_solves"] for r in ran)),
            "unsafe_steps": int(sum(r["unsafe_steps"] for r in ran)),
        }
        cell |= {f"failure_{kind}": failures.count(kind) for kind in FAILURES if kind}
        for radius in SUCCESS_RADII:
            k = sum(bool(r[f"success_r{radius}"]) for r in rs)
            lo, hi = wilson_interval(k, len(rs))
            cell |= {f"successes_r{radius}": k, f"success_rate_r{radius}": k / len(rs),
                     f"success_r{radius}_lo": lo, f"success_r{radius}_hi": hi}
        cell["median_min_distance"] = _median([r["min_distance"] for r in ran])
        for key in ("min_swept_clearance_leader", "min_swept_clearance_follower",
                    "min_separation"):  # the least over the cell's runs
            cell[key] = min((r[key] for r in ran), default=float("nan"))
        out.append(cell)
    return out
