"""Error bounds of a learned follower model by split conformal prediction (stage `calibrate`).

**The quantity.** For a learned model and horizon H (the lead planner's, ``leader.lead.horizon``),
its k-step position error, k = 1..H: from the follower's true state x^F_t at step t of a
closed-loop run, x^F_{t+1..t+k} is predicted open loop with the model's own ``rollout``, driven
by the leader's actual states and controls x^L_{t..t+k-1}, u^L_{t..t+k-1} of that run, and the
error is the Euclidean distance of the predicted position at t+k from the true one (m,
:func:`k_step_errors`). A prediction that is not finite is an infinite error (never covered).

**The data.** Closed-loop runs of the lead planner with that same model on the true follower
(``control.guidance.guide``), from start pairs of two seeds disjoint from every reported and
tuning start set (those use seeds 0-5, 11 and 2027: :data:`REPORTED_START_SEEDS`): the
calibration set and the coverage set. Each set alternates the two start kinds of
``analysis.sampling``: run i is pair i of the ``hard`` draw for even i and pair i of the
``paper_like`` draw for odd i (the two draws of one seed put the follower at the same
positions, so interleaving keeps every follower position distinct).

**Split conformal.** The score of a window is its k-step error; the radius r_k is the
ceil((n+1)(1-delta))-th smallest of the n calibration scores (:func:`conformal_radius`; infinite
when that rank exceeds n). For exchangeable scores a new score is at most r_k with probability
in [1-delta, 1-delta+1/(n+1)). The rank is computed in exact decimal arithmetic (``delta`` as
written, not its binary neighbour: (n+1)(1-0.45) is 55.00000000000001 in floats for n = 99).

**Every window, not one per run (measured).** The windows of one run are dependent, so only one
window per run is exchangeable across runs. Measured with the lead planner and models trained
on N = 2000: on DMD, 8 sets of 60 runs (seeds 1001-1008, paired calibrate / check), the
held-out coverage of every window ranged over 0.874-0.994 with one window per run (n = 60
scores: the radius is the 58th of 60, itself a noisy order statistic) and over 0.921-0.966
with every window; on 200 + 200 runs (seeds 1001 / 1002) of EDMDc, NN and Koopman, one window
per run drawn at random gave a coverage sd of 0.011-0.020 over the draws alone (14-39% of
draws outside 0.95 +- 0.02 at a given k), every window a bootstrap sd over runs of both sets
of 0.006-0.011. The target is the coverage of every planning step, which is what the lead
planner will use the radius at, so every window of a run is a score; the held-out check on a
disjoint set of runs is the judge of that choice (``calibration.json`` records it per k, and
the log warns outside 1 - delta +- 0.02). What is left is the between-run spread of both sets
(a few long runs hold many of the exceedances), which shrinks with the number of runs only;
the pipeline's counts are chosen by it and by the stage's time (params.yaml).

**numpy, not crepes.** ``crepes.ConformalRegressor`` (0.9.1) computes the same order statistic
as ``int((1 - confidence) * (n + 1)) - 1`` in floating point, one rank too high for many (n,
delta) (delta = 0.1: n = 9 gives no finite interval, n = 19, 29, ... the next larger score;
120 of 1596 (n, delta) pairs checked), it imports pandas and scipy.stats for one sort, and it
builds symmetric intervals around scalar point predictions where the score here is already a
non-negative distance. The quantile is three lines of numpy (:func:`conformal_radius`).

**The bounds.** ``<out>/bounds.json`` is ``{"delta": d, "radius_m": [r_1..r_H]}``;
``control.bounds.load_bounds`` reads and checks one (a ``DataFileError`` naming the file and
the field) for the learned lead planners, which keep the radii as margins. The calibration's
own closed loops run the lead planner without margins (no bounds exist yet: no cycle).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from stackguide.analysis.study_config import MAX_STARTS, MAX_WORKERS, StartsConfig
from stackguide.base.errors import ConfigError, StageError, require, worker_deaths
from stackguide.base.io import check_output_dir
from stackguide.base.settings import drop_unused_leader_knobs
from stackguide.base.workers import local_workers
from stackguide.control.config import GuidanceConfig, ModelConfig, PlannerConfig, check_model
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.problem import LeaderSpec
from stackguide.data.config import check_seed
from stackguide.models.base import FollowerModel
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

STAGE = "calibrate"
DEFAULT_DELTA = 0.05
COVERAGE_TOLERANCE = 0.02  # the held-out coverage is expected within 1 - delta +- this
# start seeds of the reported and tuning sets (conf/study_base.yaml's starts.seed 0, the lead
# planner's tuning and validation sets hard s0-s5 and paper s0-s1, docs/results.md, and 11):
# a calibration or coverage set drawn from one of them would not be held out
REPORTED_START_SEEDS = frozenset({0, 1, 2, 3, 4, 5, 11, 2027})  # 2027: the evaluation seed
SET_KINDS = ("hard", "paper_like")  # run i of a set is of kind SET_KINDS[i % 2]


# ---------------------------------------------------------------------------------- conformal
def _decimal(delta: float) -> Fraction:
    """delta as the decimal it was written as (0.1 -> 1/10), not its binary neighbour."""
    return Fraction(repr(float(delta)))


def conformal_rank(n: int, delta: float) -> int:
    """ceil((n+1)(1-delta)): the rank (1-based) of the split-conformal radius among n scores,
    in exact arithmetic; above n when n is too small for delta."""
    return math.ceil((n + 1) * (1 - _decimal(delta)))


def min_scores(delta: float) -> int:
    """The fewest scores whose conformal rank is at most their number: ceil((1-delta)/delta)."""
    d = _decimal(delta)
    return math.ceil((1 - d) / d)


def conformal_radius(scores: np.ndarray, delta: float) -> float:
    """The split-conformal radius of the 1-D ``scores`` (NaN-free; inf allowed): their
    ``conformal_rank``-th smallest, or inf when the rank exceeds their number."""
    s = np.sort(np.asarray(scores, dtype=float).ravel())
    j = conformal_rank(len(s), delta)
    return float(s[j - 1]) if j <= len(s) else float("inf")


def coverage(scores: np.ndarray, radius: float) -> float:
    """The fraction of ``scores`` at most ``radius`` (NaN without scores)."""
    s = np.asarray(scores, dtype=float).ravel()
    return float(np.mean(s <= radius)) if len(s) else float("nan")


# ---------------------------------------------------------------------------------- errors
def k_step_errors(model: FollowerModel, xl: np.ndarray, xf: np.ndarray, ul: np.ndarray,
                  horizon: int) -> np.ndarray:
    """The k-step position errors of one run (K steps: xl, xf (K+1, 4), ul (K, 2)): (K, horizon),
    entry [t, k-1] the distance (m) of the position predicted open loop from x^F_t with the
    run's x^L_{t..t+k-1}, u^L_{t..t+k-1} from the true x^F_{t+k}. NaN where there is no truth
    (t + k > K, or the follower's last state is NaN after an infeasible step); inf where the
    prediction is not finite. Every window t is one batch row of ``model.rollout``."""
    k_steps = len(ul)
    if k_steps == 0:
        return np.empty((0, horizon))
    t = np.arange(k_steps)[:, None]
    ahead = t + np.arange(horizon)[None]  # the input step of each prediction step
    # inputs past the run repeat its last step: only predictions past K use them, masked below
    idx = np.minimum(ahead, k_steps - 1)
    pred = model.rollout(np.asarray(xf[:k_steps], dtype=float), np.asarray(xl)[idx],
                         np.asarray(ul)[idx])
    truth = np.asarray(xf)[np.minimum(ahead + 1, k_steps)]
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.hypot(pred[..., 0] - truth[..., 0], pred[..., 1] - truth[..., 1])
    has_truth = (ahead + 1 <= k_steps) & np.isfinite(truth[..., :2]).all(axis=-1)
    err = np.where(np.isfinite(pred[..., :2]).all(axis=-1), err, np.inf)
    return np.where(has_truth, err, np.nan)


def scores(errors: list[np.ndarray], k: int) -> np.ndarray:
    """Every k-step score of a set of runs' ``k_step_errors`` (the windows with a truth)."""
    if not errors:
        return np.empty(0)
    e = np.concatenate([x[:, k - 1] for x in errors])
    return e[~np.isnan(e)]


# ---------------------------------------------------------------------------------- config
@dataclass
class StartGeometry:
    """How the start pairs of both sets are drawn (``analysis.sampling``): the follower at least
    ``min_goal_distance`` from the destination; ``hard`` runs put the leader within
    ``leader_radius`` of him, ``paper_like`` ones at ``leader_distance`` heading within
    ``heading_offset_deg`` of her bearing to the destination."""

    leader_radius: float = 2.0
    min_goal_distance: float = 2.0
    leader_distance: list[float] = field(default_factory=lambda: [0.6, 1.1])
    heading_offset_deg: float = 65.0

    def starts(self, kind: str, count: int, seed: int) -> StartsConfig:
        return StartsConfig(kind=kind, count=count, seed=seed, leader_radius=self.leader_radius,
                            min_goal_distance=self.min_goal_distance,
                            leader_distance=list(self.leader_distance),
                            heading_offset_deg=self.heading_offset_deg)


@dataclass
class SetConfig:
    """One set of closed-loop runs: ``runs`` start pairs from ``seed`` (half of each kind)."""

    seed: int = 1001
    runs: int = 100


@dataclass
class CalibrateConfig:
    """The `calibrate` stage (conf/calibrate.yaml): the model at ``model.path`` planned with by
    the learned ``planner`` under the ``leader`` problem (the lead planner), on the true
    ``follower``; the ``calibration`` set gives the radii at level 1 - ``delta``, the
    ``coverage`` set checks them; ``workers`` processes run the closed loops."""

    world: World = field(default_factory=World)
    follower: FollowerCost = field(default_factory=FollowerCost)
    leader: LeaderSpec = field(default_factory=LeaderSpec)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    delta: float = DEFAULT_DELTA
    calibration: SetConfig = field(default_factory=SetConfig)
    coverage: SetConfig = field(default_factory=lambda: SetConfig(seed=1002))
    starts: StartGeometry = field(default_factory=StartGeometry)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    workers: int = 2
    out: str = "runs/calibrate"

    @property
    def horizon(self) -> int:
        """H: the horizon of the leader problem's predictions (the lead planner's rollouts)."""
        return self.leader.lead.horizon if self.leader.uses_lead else self.leader.horizon

    def validate(self) -> None:
        world = self.world
        world.check()
        self.follower.check()
        self.leader.check(world=world)
        self.planner.validate()
        require(self.planner.kind == "learned", "planner.kind", self.planner.kind,
                "learned (a planner with a learned model: koopman, nn, dmd, edmdc); the "
                "bounds are of a learned model's predictions")
        require(0 < self.delta < 1, "delta", self.delta,
                "a miscoverage level in (0, 1), e.g. 0.05 for 95% bounds")
        for key in ("calibration", "coverage"):
            s = getattr(self, key)
            require(1 <= s.runs <= MAX_STARTS, f"{key}.runs", s.runs,
                    f"an integer in 1..{MAX_STARTS} (closed-loop runs)")
            check_seed(f"{key}.seed", s.seed)
            require(s.seed not in REPORTED_START_SEEDS, f"{key}.seed", s.seed,
                    f"a start seed disjoint from the reported and tuning sets (seeds "
                    f"{sorted(REPORTED_START_SEEDS)})")
            for kind in SET_KINDS:
                self.starts.starts(kind, s.runs, s.seed).validate(world, key="starts")
        require(self.coverage.seed != self.calibration.seed, "coverage.seed", self.coverage.seed,
                f"a seed other than calibration.seed={self.calibration.seed} (the coverage "
                "check needs held-out runs)")
        self.guidance.validate(world=world, start_distance=(
            self.starts.min_goal_distance, "starts.min_goal_distance"))
        # each run gives at most max_steps - H + 1 windows of H steps
        need = min_scores(self.delta)
        most = self.calibration.runs * max(self.guidance.max_steps - self.horizon + 1, 0)
        require(most >= need, "calibration.runs", self.calibration.runs,
                f"enough runs for delta={self.delta:g}: the radius needs at least {need} "
                f"windows of {self.horizon} steps, and {self.calibration.runs} runs of at most "
                f"guidance.max_steps={self.guidance.max_steps} steps give at most {most}")
        require(1 <= self.workers <= MAX_WORKERS, "workers", self.workers,
                f"an integer in 1..{MAX_WORKERS} (processes)")
        check_output_dir(self.out, "out", STAGE)
        path = Path(self.model.path)
        if not (path / "model.json").exists():
            raise ConfigError(f"model.path={self.model.path!r}: expected a saved model folder "
                              f"(with model.json); train it first or choose another")
        from stackguide import models

        learner = models.header(path).learner  # ModelFileError naming a broken model.json
        require(learner == self.planner.learner, "planner", self.planner.name,
                f"the planner of the model at model.path={self.model.path!r}, a {learner} "
                f"model (planner={learner})")
        check_model(path, self.planner, world)  # and fit in this world


# ---------------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunErrors:
    """One closed-loop run of a set: its index and start kind, how it ended, its steps and its
    ``k_step_errors`` (steps, H)."""

    set: str
    index: int
    kind: str
    reason: str
    steps: int
    errors: np.ndarray


def set_starts(cfg: CalibrateConfig, s: SetConfig) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The start pairs of a set, (kind, leader [x, y, th], follower [x, y, th]) per run: run i
    is pair i of the draw of kind SET_KINDS[i % 2] from the set's seed."""
    draws = {kind: cfg.starts.starts(kind, s.runs, s.seed).sample(cfg.world, key="starts")
             for kind in SET_KINDS}
    out = []
    for i in range(s.runs):
        kind = SET_KINDS[i % len(SET_KINDS)]
        leaders, followers = draws[kind]
        out.append((kind, leaders[i], followers[i]))
    return out


def _run_chunk(cfg: CalibrateConfig, jobs: list[tuple]) -> list[RunErrors]:
    """Build the planner once and run the chunk's jobs (set name, index, kind, leader0,
    follower0) in this process (a joblib worker or the stage's own)."""
    from stackguide import models
    from stackguide.control.planners import make_planner

    model = models.load(cfg.model.path)
    planner = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model)
    follower = TrueFollower(cfg.follower, cfg.world)
    out = []
    for name, i, kind, leader0, follower0 in jobs:
        run = guide(planner, cfg.world, heading_state(*leader0), heading_state(*follower0),
                    follower, max_steps=cfg.guidance.max_steps,
                    reach_radius=cfg.guidance.reach_radius)
        out.append(RunErrors(name, i, kind, run.reason, run.steps,
                             k_step_errors(model, run.xl, run.xf, run.ul, cfg.horizon)))
    return out


def run_sets(cfg: CalibrateConfig, progress: bool = True) -> dict[str, list[RunErrors]]:
    """Every run of both sets on ``cfg.workers`` processes: {"calibration": [...], "coverage":
    [...]}, each in run order (the result does not depend on the workers)."""
    from joblib import Parallel, delayed

    jobs = [(name, i, kind, leader0, follower0)
            for name in ("calibration", "coverage")
            for i, (kind, leader0, follower0) in enumerate(set_starts(cfg, getattr(cfg, name)))]
    workers = min(cfg.workers, len(jobs))
    # interleaved chunks: long and short runs spread over the workers, a planner built per chunk
    chunks = [jobs[w::workers] for w in range(workers)]
    done: dict[tuple[str, int], RunErrors] = {}
    bar = tqdm(total=len(jobs), desc=STAGE, disable=not progress)
    with contextlib.closing(bar), local_workers(), worker_deaths("workers", cfg.workers,
                                                                 "no bounds were written"):
        parallel = Parallel(n_jobs=workers, return_as="generator_unordered")
        for rows in parallel(delayed(_run_chunk)(cfg, chunk) for chunk in chunks):
            done |= {(r.set, r.index): r for r in rows}
            bar.update(len(rows))
    return {name: [done[(name, i)] for i in range(getattr(cfg, name).runs)]
            for name in ("calibration", "coverage")}


# ---------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Calibration:
    """The radii and their check, per k = 1..H (lists of length H)."""

    delta: float
    radius_m: list[float]
    rank: list[int]
    windows_calibration: list[int]
    windows_coverage: list[int]
    coverage: list[float]
    mean_error_m: list[float]

    @property
    def horizon(self) -> int:
        return len(self.radius_m)

    def within_target(self, tolerance: float = COVERAGE_TOLERANCE) -> list[bool]:
        """Per k, whether the held-out coverage is within 1 - delta +- tolerance."""
        return [abs(c - (1 - self.delta)) <= tolerance for c in self.coverage]

    def rows(self) -> list[dict[str, Any]]:
        """One row per k, for calibration.csv."""
        return [{"k": k + 1, "windows_calibration": self.windows_calibration[k],
                 "rank": self.rank[k], "radius_m": self.radius_m[k],
                 "mean_error_m": self.mean_error_m[k],
                 "windows_coverage": self.windows_coverage[k], "coverage": self.coverage[k],
                 "target": 1 - self.delta} for k in range(self.horizon)]


def calibrate(sets: dict[str, list[RunErrors]], delta: float, horizon: int) -> Calibration:
    """The split-conformal radius of every k from the calibration set's windows and its
    coverage of the coverage set's; StageError (naming the key to raise) when a set has too
    few windows of some k for delta, or the model's predictions are not finite."""
    cal = [r.errors for r in sets["calibration"]]
    cov = [r.errors for r in sets["coverage"]]
    radius, rank, n_cal, n_cov, covered, mean = [], [], [], [], [], []
    for k in range(1, horizon + 1):
        s, c = scores(cal, k), scores(cov, k)
        if len(s) < min_scores(delta):
            raise StageError(f"only {len(s)} calibration windows of {k} steps (runs shorter "
                             f"than {k} steps give none); delta={delta:g} needs at least "
                             f"{min_scores(delta)}: raise calibration.runs")
        if not len(c):
            raise StageError(f"no coverage window of {k} steps (every run ended sooner): "
                             "raise coverage.runs")
        r = conformal_radius(s, delta)
        if not math.isfinite(r):
            bad = int(np.sum(~np.isfinite(s)))
            raise StageError(f"the model's {k}-step predictions are not finite in {bad} of "
                             f"{len(s)} calibration windows: no finite radius at delta="
                             f"{delta:g}")
        radius.append(r)
        rank.append(conformal_rank(len(s), delta))
        n_cal.append(len(s))
        n_cov.append(len(c))
        covered.append(coverage(c, r))
        mean.append(float(np.mean(s)))
    return Calibration(delta, radius, rank, n_cal, n_cov, covered, mean)


def outcomes(runs: list[RunErrors]) -> dict[str, int]:
    """How the runs of a set ended: {reason: count}, sorted by reason."""
    counts: dict[str, int] = {}
    for r in runs:
        counts[r.reason] = counts.get(r.reason, 0) + 1
    return dict(sorted(counts.items()))


def settings(cfg: CalibrateConfig) -> dict[str, Any]:
    """The stage's resolved settings (config.json): the config without ``out`` and
    ``workers`` (they do not change the numbers) and the knobs of planners its leader problem
    does not use."""
    record = dataclasses.asdict(cfg)
    for key in ("out", "workers"):
        record.pop(key, None)
    drop_unused_leader_knobs(record["leader"])
    return record


def model_record(model: FollowerModel, path: str) -> dict[str, Any]:
    """What calibration.json records of the model: its folder, learner, the world and data
    md5 its model.json holds, N, seed and training run."""
    header = model.header
    meta = header.meta if header is not None else {}
    return {"path": path, "learner": model.learner,
            "world": header.world if header is not None else None,
            "world_sha256": header.world_sha256 if header is not None else None,
            "data_md5": header.data_md5 if header is not None else None,
            "n": meta.get("n"), "seed": meta.get("seed"),
            "mlflow_run_id": meta.get("mlflow_run_id")}


def report(cfg: CalibrateConfig, result: Calibration, sets: dict[str, list[RunErrors]],
           model: dict[str, Any], seconds: float) -> dict[str, Any]:
    """calibration.json: the radii and how far to trust them (windows, ranks, the held-out
    coverage per k, the runs and how they ended, the sets' seeds and counts, the model)."""
    return {
        "delta": result.delta, "horizon": result.horizon, "radius_m": result.radius_m,
        "rank": result.rank, "scores": "every window of every run (k-step position error, m)",
        "windows": {"calibration": result.windows_calibration,
                    "coverage": result.windows_coverage},
        "coverage": result.coverage, "coverage_target": 1 - result.delta,
        "coverage_tolerance": COVERAGE_TOLERANCE, "within_target": result.within_target(),
        "mean_error_m": result.mean_error_m,
        "sets": {name: {"seed": getattr(cfg, name).seed, "runs": len(sets[name]),
                        "kinds": list(SET_KINDS), "steps": int(sum(r.steps for r in sets[name])),
                        "outcomes": outcomes(sets[name])}
                 for name in ("calibration", "coverage")},
        "model": model, "seconds": seconds}


def error_arrays(sets: dict[str, list[RunErrors]], horizon: int) -> dict[str, np.ndarray]:
    """errors.npz: per set, every run's ``k_step_errors`` padded with NaN to (runs, K_max, H),
    its steps (runs,) and start kinds (runs,) as strings; the scores of k are the non-NaN
    entries of [:, :, k - 1]."""
    out: dict[str, np.ndarray] = {}
    for name, runs in sets.items():
        longest = max((r.steps for r in runs), default=0)
        e = np.full((len(runs), longest, horizon), np.nan)
        for i, r in enumerate(runs):
            e[i, :r.steps] = r.errors
        out[name] = e
        out[f"{name}_steps"] = np.array([r.steps for r in runs], dtype=np.int64)
        out[f"{name}_kinds"] = np.array([r.kind for r in runs], dtype=str)
    return out


def run_calibration(cfg: CalibrateConfig, progress: bool = True,
                    ) -> tuple[Calibration, dict[str, list[RunErrors]], float]:
    """Both sets' runs and the radii with their check; the seconds it took."""
    start = time.perf_counter()
    sets = run_sets(cfg, progress=progress)
    result = calibrate(sets, cfg.delta, cfg.horizon)
    return result, sets, time.perf_counter() - start


# ---------------------------------------------------------------------------------- bounds
def bounds_record(result: Calibration) -> dict[str, Any]:
    """The bounds.json of a calibration."""
    return {"delta": result.delta, "radius_m": list(result.radius_m)}


