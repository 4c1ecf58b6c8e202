"""Typed configs of the planners and of the `guide` stage, with validation naming the key.

Hydra merges ``conf/guide.yaml`` and its groups (``leader/``, ``planner/``, ``start/``) into
:class:`GuideConfig`; ``validate()`` checks ranges and cross-conditions before any work, each
failure a :class:`stackguide.config.ConfigError` that names the full key.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from stackguide.base.errors import ConfigError, require, require_name
from stackguide.base.io import check_output_dir
from stackguide.control.lead import LeadSpec
from stackguide.control.model_based import BarrierSpec
from stackguide.control.ocp import SOLVERS, TARGET_COSTS, LeaderSpec, SolverSpec
from stackguide.sim.config import FollowerConfig, WorldConfig, check_valid_position
from stackguide.sim.world import World, heading_state

PLANNER_KINDS = ("learned", "model_based")
LEADER_PROBLEMS = ("horizon", "lead")


def _finite(key: str, value: float, lo: float, hi: float, what: str) -> float:
    """value as a float in [lo, hi], else a ConfigError naming key."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and lo <= value <= hi
    require(ok, key, value, what)
    return float(value)


@dataclass
class LeadConfig:
    """The lead planner's knobs (ours; see ``planners.lead``): the candidate family (gaps in m
    x heading offsets in rad), rollout horizon, policy gains, score weights, the obstacle clamp
    of learned predictions, the distance field and the cross-entropy refinement."""

    # defaults are LeadSpec's (one place); lists here, as Hydra overrides need them
    gaps: list[float] = field(default_factory=lambda: list(LeadSpec.gaps))
    offsets: list[float] = field(default_factory=lambda: list(LeadSpec.offsets))
    horizon: int = LeadSpec.horizon
    blend: float = LeadSpec.blend
    heading_bias: float = LeadSpec.heading_bias
    speed_gain: float = LeadSpec.speed_gain
    slide_clearance: float = LeadSpec.slide_clearance
    slide_push: float = LeadSpec.slide_push
    path_weight: float = LeadSpec.path_weight
    terminal_weight: float = LeadSpec.terminal_weight
    clamp: bool = LeadSpec.clamp
    keep_previous: bool = LeadSpec.keep_previous
    switch_margin: float = LeadSpec.switch_margin
    field_spacing: float = LeadSpec.field_spacing
    field_clearance: float = LeadSpec.field_clearance
    refine_iterations: int = LeadSpec.refine_iterations
    refine_samples: int = LeadSpec.refine_samples
    refine_elite: int = LeadSpec.refine_elite
    seed: int = LeadSpec.seed

    def build(self, key: str = "leader.lead") -> LeadSpec:
        require(1 <= len(self.gaps) <= 50, f"{key}.gaps", list(self.gaps), "1 to 50 gaps")
        gaps = tuple(_finite(f"{key}.gaps", g, 0.05, 10.0, "gaps in [0.05, 10] m")
                     for g in self.gaps)
        require(1 <= len(self.offsets) <= 50, f"{key}.offsets", list(self.offsets),
                "1 to 50 offsets")
        offsets = tuple(_finite(f"{key}.offsets", o, -np.pi, np.pi, "offsets in [-pi, pi] rad")
                        for o in self.offsets)
        require(1 <= self.horizon <= 100, f"{key}.horizon", self.horizon, "an integer in 1..100")
        reals = {name: _finite(f"{key}.{name}", getattr(self, name), lo, hi, f"a number in "
                               f"[{lo}, {hi}]")
                 for name, lo, hi in (("blend", 0.01, 10.0), ("heading_bias", 0.0, 10.0),
                                      ("speed_gain", 0.01, 100.0),
                                      ("slide_clearance", 0.0, 5.0), ("slide_push", 0.0, 10.0),
                                      ("path_weight", 0.0, 100.0),
                                      ("terminal_weight", 0.0, 100.0),
                                      ("switch_margin", 0.0, 100.0),
                                      ("field_spacing", 0.02, 0.5),
                                      ("field_clearance", 0.0, 1.0))}
        require(reals["path_weight"] + reals["terminal_weight"] > 0, f"{key}.terminal_weight",
                self.terminal_weight, "a positive number when path_weight is 0")
        require(0 <= self.refine_iterations <= 20, f"{key}.refine_iterations",
                self.refine_iterations, "an integer in 0..20")
        require(1 <= self.refine_samples <= 10000, f"{key}.refine_samples", self.refine_samples,
                "an integer in 1..10000")
        require(1 <= self.refine_elite <= len(gaps) * len(offsets), f"{key}.refine_elite",
                self.refine_elite, f"an integer in 1..{len(gaps) * len(offsets)} (the family)")
        return LeadSpec(gaps, offsets, int(self.horizon),
                        clamp=bool(self.clamp), keep_previous=bool(self.keep_previous),
                        refine_iterations=int(self.refine_iterations),
                        refine_samples=int(self.refine_samples),
                        refine_elite=int(self.refine_elite), seed=int(self.seed), **reals)


def _diag(key: str, value: Sequence[float], nonnegative: bool = True) -> tuple[float, float]:
    require(len(value) == 2, key, list(value), "a list of 2 numbers (a diagonal)")
    out = (float(value[0]), float(value[1]))
    require(all(np.isfinite(out)), key, list(value), "finite numbers")
    if nonnegative:
        require(min(out) >= 0, key, list(value), "numbers >= 0")
    return out


@dataclass
class LeaderConfig:
    """The leader's problem. ``problem: horizon`` is the paper's horizon NLP (T = 5,
    Q1 = diag(2,2), R = diag(2,1), Q2 switched at lambda = 1 between diag(1,1) near the
    follower and diag(0.1,0.1) away from him), with ``target_cost`` the paper's "euclidean" or
    our "geodesic" (see planners.ocp); ``problem: lead`` is our lead planner (``lead``, see
    planners.lead), which keeps only R, for the control cost of a run. ``name`` labels the
    runs (conf/leader/<name>.yaml)."""

    name: str = "paper"
    problem: str = "horizon"
    # the problem's defaults are LeaderSpec's (one place); lists here, as Hydra sets them
    horizon: int = LeaderSpec.horizon
    q_follower: list[float] = field(default_factory=lambda: list(LeaderSpec.q_follower))
    r: list[float] = field(default_factory=lambda: list(LeaderSpec.r))
    q_target_near: list[float] = field(default_factory=lambda: list(LeaderSpec.q_target_near))
    q_target_far: list[float] = field(default_factory=lambda: list(LeaderSpec.q_target_far))
    switch_distance: float = LeaderSpec.switch_distance
    stand_in_order: int = LeaderSpec.stand_in_order
    safety_margin: float = LeaderSpec.safety_margin
    target_cost: str = LeaderSpec.target_cost
    field_spacing: float = LeaderSpec.field_spacing
    lead: LeadConfig = field(default_factory=LeadConfig)

    def build(self, key: str = "leader") -> LeaderSpec:
        require(bool(self.name) and self.name.replace("_", "").replace("-", "").isalnum(),
                f"{key}.name", self.name, "a label of letters, digits, '_' or '-'")
        require(self.problem in LEADER_PROBLEMS, f"{key}.problem", self.problem,
                f"one of {', '.join(LEADER_PROBLEMS)}")
        lead = self.lead.build(f"{key}.lead") if self.problem == "lead" else None
        require(1 <= self.horizon <= 50, f"{key}.horizon", self.horizon, "an integer in 1..50")
        r = _diag(f"{key}.r", self.r)
        require(min(r) > 0, f"{key}.r", list(self.r), "positive numbers")
        require(self.switch_distance >= 0, f"{key}.switch_distance", self.switch_distance,
                "a distance >= 0")
        require(self.stand_in_order >= 2 and self.stand_in_order % 2 == 0,
                f"{key}.stand_in_order", self.stand_in_order, "an even integer >= 2")
        require(0 <= self.safety_margin < 0.5, f"{key}.safety_margin", self.safety_margin,
                "a number in [0, 0.5)")
        require(self.target_cost in TARGET_COSTS, f"{key}.target_cost", self.target_cost,
                f"one of {', '.join(TARGET_COSTS)}")
        require(0.01 <= self.field_spacing <= 0.5, f"{key}.field_spacing", self.field_spacing,
                "a grid spacing in [0.01, 0.5] m")
        return LeaderSpec(int(self.horizon), _diag(f"{key}.q_follower", self.q_follower), r,
                          _diag(f"{key}.q_target_near", self.q_target_near),
                          _diag(f"{key}.q_target_far", self.q_target_far),
                          float(self.switch_distance), int(self.stand_in_order),
                          float(self.safety_margin), self.target_cost,
                          float(self.field_spacing), lead)


@dataclass
class SolverConfig:
    """SolverSpec as Hydra sets it; its defaults are SolverSpec's (conf/planner/ sets each)."""

    name: str = SolverSpec.name
    jit: bool = SolverSpec.jit
    max_iter: int = SolverSpec.max_iter
    tol: float = SolverSpec.tol
    fallback: str = SolverSpec.fallback

    def build(self, key: str) -> SolverSpec:
        require(self.name in SOLVERS, f"{key}.name", self.name, f"one of {', '.join(SOLVERS)}")
        require(self.fallback in ("", *SOLVERS), f"{key}.fallback", self.fallback,
                f"'' (none) or one of {', '.join(SOLVERS)}")
        require(self.max_iter >= 1, f"{key}.max_iter", self.max_iter, "an integer >= 1")
        require(0 < self.tol < 1, f"{key}.tol", self.tol, "a tolerance in (0, 1)")
        return SolverSpec(self.name, bool(self.jit), int(self.max_iter), float(self.tol),
                          self.fallback)


@dataclass
class BarrierConfig:
    """The model-based planner's model of the follower: his cost plus -mu sum log(g)."""

    mu: float = BarrierSpec.mu  # defaults: BarrierSpec's
    relax: float = BarrierSpec.relax
    stand_in_order: int = BarrierSpec.stand_in_order

    def build(self, key: str) -> BarrierSpec:
        require(np.isfinite(self.mu) and self.mu > 0, f"{key}.mu", self.mu, "a positive number")
        require(0 < self.relax < 1, f"{key}.relax", self.relax, "a number in (0, 1)")
        require(self.stand_in_order >= 2 and self.stand_in_order % 2 == 0,
                f"{key}.stand_in_order", self.stand_in_order, "an even integer >= 2")
        return BarrierSpec(float(self.mu), float(self.relax), int(self.stand_in_order))


@dataclass
class PlannerConfig:
    """``kind: learned`` plans with the model at ``model.path``; ``kind: model_based`` knows the
    follower (``barrier`` is used by it only)."""

    name: str = "koopman"
    kind: str = "learned"
    learner: str = "koopman"
    solver: SolverConfig = field(default_factory=SolverConfig)
    barrier: BarrierConfig = field(default_factory=BarrierConfig)

    def validate(self, key: str = "planner") -> None:
        require_name(self.name, f"{key}.name")
        require(self.kind in PLANNER_KINDS, f"{key}.kind", self.kind,
                f"one of {', '.join(PLANNER_KINDS)}")
        if self.kind == "learned":
            require(bool(self.learner), f"{key}.learner", self.learner, "a learner name")
        self.solver.build(f"{key}.solver")
        self.barrier.build(f"{key}.barrier")


@dataclass
class StartConfig:
    """Start states as [x, y, theta] (theta in radians); ``name`` labels the run."""

    name: str = "A"
    leader: list[float] = field(default_factory=lambda: [1.0, 8.0, 1.0])
    follower: list[float] = field(default_factory=lambda: [0.1, 8.5, 0.1])

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """(x^L_0, x^F_0), each (4,) = [px, py, cos th, sin th]."""
        return heading_state(*self.leader), heading_state(*self.follower)

    def validate(self, world: World, key: str = "start", presets: Path | None = None) -> None:
        require_name(self.name, f"{key}.name")  # it names the run's output folder
        for robot in ("leader", "follower"):
            value = getattr(self, robot)
            require(len(value) == 3 and all(np.isfinite(np.asarray(value, dtype=float))),
                    f"{key}.{robot}", list(value), "[x, y, theta] as 3 finite numbers")
            check_valid_position(world, value[:2], f"{key}.{robot}")
            if abs(value[2]) > 2 * np.pi:
                warnings.warn(f"{key}.{robot}: heading {value[2]!r} is read as radians (it is "
                              "outside [-2 pi, 2 pi]; for degrees convert, e.g. 90 -> 1.5708)",
                              stacklevel=2)
        preset = presets / f"{self.name}.yaml" if presets is not None else None
        if preset is not None and preset.is_file():
            ref = OmegaConf.load(preset)
            same = all(np.allclose(np.asarray(getattr(self, r), dtype=float),
                                   np.asarray(ref[r], dtype=float)) for r in ("leader", "follower"))
            require(same, f"{key}.name", self.name,
                    f"a new name for a start that differs from the preset {preset.name} "
                    "(set start.name=... so the run does not pass for the preset)")


@dataclass
class ModelConfig:
    path: str = ""


@dataclass
class GuidanceConfig:
    max_steps: int = 150
    reach_radius: float = 0.5

    def validate(self, key: str = "guidance") -> None:
        require(self.max_steps >= 1, f"{key}.max_steps", self.max_steps, "an integer >= 1")
        require(self.reach_radius > 0, f"{key}.reach_radius", self.reach_radius,
                "a positive distance")


@dataclass
class GuideConfig:
    world: WorldConfig = field(default_factory=WorldConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    leader: LeaderConfig = field(default_factory=LeaderConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    start: StartConfig = field(default_factory=StartConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    out: str = "runs/guide"

    def validate(self, presets: Path | None = None) -> None:
        """Check every key; ``presets`` is the folder of named starts (conf/start by default)."""
        if presets is None:
            from stackguide.base.paths import CONF_DIR

            presets = CONF_DIR / "start"
        world = self.world.build()
        self.follower.build()
        self.leader.build()
        self.planner.validate()
        self.start.validate(world, presets=presets)
        self.guidance.validate()
        check_output_dir(self.out, "out", "guide")
        if self.planner.kind == "learned":
            path = Path(self.model.path)
            if not (path / "model.json").exists():
                raise ConfigError(f"model.path={self.model.path!r}: expected a saved model "
                                  f"folder (with model.json); train it first or choose another")
            check_model(path, self.planner, world)


def check_model(folder: Path, planner: PlannerConfig, world: World) -> None:
    """ModelFileError naming the file unless the model folder's model.json is sound and of the
    planner's learner and the world's dt (read before any work; the tensors are read later)."""
    from stackguide import models

    models.header(folder).check_fits(planner.learner, world.dt, f"planner {planner.name}")
