"""A study's configuration (conf/random_starts.yaml, no_guidance.yaml, robustness.yaml and the
lead studies): its start pairs, model seeds, conditions, models and planners, checked before
any run (``StudyConfig.validate``), and where its learned planners' models are
(``model_path``)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stackguide.analysis.observation import NOISE_MIN_ACCEPTANCE, noise_acceptance
from stackguide.analysis.sampling import (
    sample_group_starts,
    sample_paper_like_pairs,
    sample_start_pairs,
)
from stackguide.base.errors import ConfigError, require, require_memory, require_name
from stackguide.base.io import check_output_dir
from stackguide.base.paths import model_folder
from stackguide.control.config import BoundsConfig, GuidanceConfig, PlannerConfig, check_model
from stackguide.control.problem import GroupSpec, LeaderSpec
from stackguide.data.config import box_diagonal, check_seed, check_world_length
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

NO_LEADER = "none"  # the planner name of runs without guidance: the leader stands still
MAX_STARTS = 10000  # start pairs of a study (the full study has 100)
MAX_MODEL_N = 10**9
MAX_WORKERS = max(32, 4 * (os.cpu_count() or 1))  # processes of a study
WEIGHT_FACTORS = (1e-3, 1e3)  # the range a condition may scale the follower's weights in
START_KINDS = ("hard", "paper_like", "group")
MAX_FOLLOWERS = 10  # followers of a group in a study's condition
BACKENDS = ("local", "dask")  # where a study's closed loops run: local processes, a Dask cluster


@dataclass
class StartsConfig:
    """Random start pairs (``stackguide.analysis.sampling``), ``count`` of them from ``seed``.

    ``kind: hard`` (``sample_start_pairs``): the leader uniform over the valid part of the disc
    of radius ``leader_radius`` around the follower, both headings uniform. ``kind: paper_like``
    (``sample_paper_like_pairs``): the leader at a distance ~ U[``leader_distance``] from him,
    her heading the bearing to the destination within +-``heading_offset_deg`` degrees, his
    uniform. Both: the follower uniform over valid positions at least ``min_goal_distance``
    from the destination (workspace units). ``kind: group`` (``sample_group_starts``, for a
    condition of k followers): the leader uniform over valid positions, each follower uniform
    over the valid part of the disc of radius ``leader_radius`` around her, at least
    ``min_apart`` from her and from the others and ``min_goal_distance`` from the destination,
    headings uniform; each k its own sets.
    """

    kind: str = "hard"
    count: int = 100
    seed: int = 0
    leader_radius: float = 2.0
    min_goal_distance: float = 2.0
    leader_distance: list[float] = field(default_factory=lambda: [0.6, 1.1])
    heading_offset_deg: float = 65.0
    min_apart: float = 0.5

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
        if self.kind == "group":
            require(world.separation <= self.min_apart <= self.leader_radius,
                    f"{key}.min_apart", self.min_apart,
                    f"a distance in [world.separation={world.separation:g}, "
                    f"{key}.leader_radius={self.leader_radius:g}] m (the robots' least start "
                    "distance)")

    def sample(self, world: World, key: str = "starts", followers: int = 1
               ) -> tuple[np.ndarray, np.ndarray]:
        """The start sets: (leader (count, 3), follower (count, 3), or (count, k, 3) for a
        group of k = ``followers`` >= 2) as [x, y, theta]; a ConfigError naming the key when
        the request cannot be met (bounded sampling)."""
        if self.kind == "group":
            leaders, group = sample_group_starts(world, followers, self.count, self.seed,
                                                 self.leader_radius, self.min_apart,
                                                 self.min_goal_distance, key=key)
            return leaders, (group if followers > 1 else group[:, 0])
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
    follower without the leader's terms in his cost and a leader standing still (no guidance);
    ``followers``: the runs guide a group of this many followers (``starts.kind: group``, the
    lead problem), each run at most ``guidance.max_steps`` + ``guidance.steps_per_follower``
    (k - 1) steps. ``name`` must be unique in the study (it keys the draws and the summary
    cells).
    """

    name: str = "nominal"
    weight_range: list[float] = field(default_factory=list)
    noise: float = 0.0
    alone: bool = False
    followers: int = 1


@dataclass
class ModelsConfig:
    dir: str = "models"
    n: int = 10000
    seed: int = 0
    # the calibrate stage's out: <bounds>/<learner>/bounds.json are the error radii a learned
    # lead planner keeps (those of its model seed 0 for every seed); "" for none
    bounds: str = ""

    def margins(self, planner: PlannerConfig, leader: LeaderSpec) -> np.ndarray | None:
        """A learned planner's radii (H,) [m] under the lead score (lead, mppi), or None."""
        if not self.bounds or planner.kind != "learned" or not leader.uses_lead_score:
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
    group: GroupSpec = field(default_factory=GroupSpec)  # a group's lead planner (k >= 2)
    seed: int = 0  # of the weight perturbations and observation noise per (condition, start)
    workers: int = 2  # local processes (backend local); a cluster runs on all of its workers
    backend: str = "local"  # local | dask: where the closed loops run (analysis.campaign)
    scheduler: str = ""  # backend dask: the scheduler's address, e.g. tcp://10.0.0.5:8786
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
        require(self.backend in BACKENDS, "backend", self.backend, f"one of {', '.join(BACKENDS)}")
        if self.backend == "dask":
            require(bool(self.scheduler), "scheduler", self.scheduler,
                    "the Dask scheduler's address for backend=dask, e.g. tcp://host:8786")
        else:
            require(not self.scheduler, "scheduler", self.scheduler,
                    "no address with backend=local (set backend=dask to use a cluster)")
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
        self.group.check()
        for i, c in enumerate(self.conditions):
            key = f"conditions[{i}]"
            require(1 <= c.followers <= MAX_FOLLOWERS, f"{key}.followers", c.followers,
                    f"an integer in 1..{MAX_FOLLOWERS} (the followers of a group)")
            if c.followers > 1 or self.starts.kind == "group":
                require(self.starts.kind == "group", "starts.kind", self.starts.kind,
                        f"group for {key}.followers={c.followers} (start sets of a group)")
                require(not c.alone and not c.weight_range and c.noise == 0, key, c.name,
                        "a group's condition without alone, weight_range or noise (it sets "
                        "only followers)")
                require(self.leader.uses_lead, "leader.problem", self.leader.problem,
                        f"'lead' (leader: lead) to guide a group of {c.followers} followers "
                        f"({key}.followers): the paper's horizon problem plans for one")
            self.guidance.steps_for(c.followers, f"{key}.followers")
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
