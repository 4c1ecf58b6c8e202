"""Typed configs of the planners and of the `guide` stage, with validation naming the key.

Hydra merges ``conf/guide.yaml`` and its groups (``leader/``, ``planner/``, ``start/``) into
:class:`GuideConfig`, whose world, follower, leader, solver and barrier are the frozen domain
specs themselves (``World``, ``FollowerCost``, ``control.problem``, ``BarrierSpec``);
``validate()`` checks ranges and cross-conditions before any work, each failure a
``ConfigError`` that names the full key.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
from omegaconf import OmegaConf

from stackguide.base.errors import ConfigError, require, require_name
from stackguide.base.io import check_output_dir
from stackguide.control.bounds import load_bounds
from stackguide.control.model_based import BarrierSpec
from stackguide.control.problem import GroupSpec, LeaderSpec, LeadPolicy, SolverSpec
from stackguide.data.config import box_side
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, check_valid_position, heading_state

PLANNER_KINDS = ("learned", "model_based", "no_model", "herding")
GROUP_KINDS = ("no_model", "herding")  # the kinds that plan for a group of followers


@dataclass
class PlannerConfig:
    """``kind: learned`` plans with the model at ``model.path``; ``kind: model_based`` knows the
    follower (``barrier`` is used by it only); ``kind: no_model`` is the no-model baseline of
    the lead problem (``control.lead.NoModelPlanner``): it applies the one lead policy
    ``policy`` and needs ``leader.problem: lead`` (``leader=lead``); ``kind: herding`` is the
    herding baseline for a group (``control.herding``), with the same policy and needs."""

    name: str = "koopman"
    kind: str = "learned"
    learner: str = "koopman"
    solver: SolverSpec = field(default_factory=SolverSpec)
    barrier: BarrierSpec = field(default_factory=BarrierSpec)
    policy: LeadPolicy = field(default_factory=LeadPolicy)

    def validate(self, key: str = "planner", leader: LeaderSpec | None = None,
                 world: World | None = None) -> None:
        """Every key; with the ``leader``, that it is a problem this kind plans (``check_leader``);
        with the ``world``, the policy's lengths too."""
        require_name(self.name, f"{key}.name")
        require(self.kind in PLANNER_KINDS, f"{key}.kind", self.kind,
                f"one of {', '.join(PLANNER_KINDS)}")
        if self.kind == "learned":
            require(bool(self.learner), f"{key}.learner", self.learner, "a learner name")
        self.solver.check(f"{key}.solver")
        self.barrier.check(f"{key}.barrier")
        if self.kind in GROUP_KINDS:
            self.policy.check(f"{key}.policy", world)
        if leader is not None:
            self.check_leader(leader, key)

    def check_leader(self, leader: LeaderSpec, key: str = "planner") -> None:
        """ConfigError naming ``<key>.kind`` and ``leader.problem`` unless this kind plans the
        leader problem ``leader``: the no-model baseline is one policy of the lead planner's
        family, so it needs the lead problem (its field and policy knobs)."""
        if self.kind in GROUP_KINDS:
            require(leader.uses_lead, f"{key}.kind", self.kind,
                    f"leader.problem='lead' (leader=lead) for the {self.kind} baseline, which "
                    f"steers by the lead policies; leader={leader.name} has leader.problem="
                    f"{leader.problem!r}")


@dataclass
class StartConfig:
    """Start states as [x, y, theta] (theta in radians); ``name`` labels the run. ``followers``
    ([[x, y, theta], ...], k >= 1), when set, are the followers' starts in place of
    ``follower``: a group when k >= 2."""

    name: str = "A"
    leader: list[float] = field(default_factory=lambda: [1.0, 8.0, 1.0])
    follower: list[float] = field(default_factory=lambda: [0.1, 8.5, 0.1])
    followers: Optional[list[Any]] = None  # noqa: UP045 (OmegaConf reads no X | None)

    @property
    def follower_starts(self) -> list:
        """The followers' [x, y, theta] starts: ``followers`` when set, else [``follower``]."""
        return [self.follower] if self.followers is None else list(self.followers)

    @property
    def group(self) -> bool:
        """Whether the start is a group's (k >= 2 followers)."""
        return len(self.follower_starts) >= 2

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """(x^L_0 (4,), x^F_0) as [px, py, cos th, sin th]: x^F_0 (4,) for one follower, (k, 4)
        for a group."""
        xf = [heading_state(*f) for f in self.follower_starts]
        return heading_state(*self.leader), (np.stack(xf) if self.group else xf[0])

    def validate(self, world: World, key: str = "start", presets: Path | None = None) -> None:
        require_name(self.name, f"{key}.name")  # it names the run's output folder
        robots = [(f"{key}.leader", self.leader)]
        if self.followers is None:
            robots.append((f"{key}.follower", self.follower))
        else:
            require(len(self.followers) >= 1, f"{key}.followers", list(self.followers),
                    "at least one follower, [[x, y, theta], ...]")
            robots += [(f"{key}.followers[{i}]", f) for i, f in enumerate(self.followers)]
        for name, value in robots:
            require(_is_pose(value), name, value, "[x, y, theta] as 3 finite numbers")
            check_valid_position(world, value[:2], name)
            if abs(value[2]) > 2 * np.pi:
                warnings.warn(f"{name}: heading {value[2]!r} is read as radians (it is "
                              "outside [-2 pi, 2 pi]; for degrees convert, e.g. 90 -> 1.5708)",
                              stacklevel=2)
        for i, (name, value) in enumerate(robots[1:], start=1):
            for other, there in robots[:i]:
                apart = float(np.hypot(*np.subtract(value[:2], there[:2])))
                require(apart >= world.separation, name, list(value),
                        f"a position at least world.separation={world.separation:g} m from "
                        f"{other}'s (it is {apart:.3g} m)")
        preset = presets / f"{self.name}.yaml" if presets is not None else None
        if preset is not None and preset.is_file():
            ref = OmegaConf.load(preset)
            same = self.followers is None and all(
                np.allclose(np.asarray(getattr(self, r), dtype=float),
                            np.asarray(ref[r], dtype=float)) for r in ("leader", "follower"))
            require(same, f"{key}.name", self.name,
                    f"a new name for a start that differs from the preset {preset.name} "
                    "(set start.name=... so the run does not pass for the preset)")


def _is_pose(value: Any) -> bool:
    """Whether ``value`` is [x, y, theta]: a list of 3 finite numbers."""
    try:
        return len(value) == 3 and bool(np.isfinite(np.asarray(value, dtype=float)).all())
    except (TypeError, ValueError):
        return False


@dataclass
class ModelConfig:
    path: str = ""


@dataclass
class BoundsConfig:
    """A learned model's error bounds (a bounds.json, or the calibrate folder holding one): the
    radii [m] a learned lead planner keeps around its predictions; "" for none."""

    path: str = ""

    def margins(self, planner: PlannerConfig, leader: LeaderSpec,
                key: str = "bounds.path") -> np.ndarray | None:
        """The radii (H,) [m] for the lead horizon, checked (DataFileError naming the file),
        or None without a path; a ConfigError when the planner is not learned (the exact and
        the no-model planners keep no error bounds)."""
        if not self.path:
            return None
        require(planner.kind == "learned", key, self.path,
                f"no bounds for planner kind {planner.kind} (only a learned model has errors "
                "to bound)")
        return np.asarray(load_bounds(self.path, horizon=leader.lead.horizon).radius_m)


@dataclass
class GuidanceConfig:
    """A closed loop's bounds: at most ``max_steps`` steps, ``steps_per_follower`` more for each
    follower of a group past the first (``steps_for``); reached within ``reach_radius``."""

    max_steps: int = 150
    reach_radius: float = 0.5
    steps_per_follower: int = 0

    def steps_for(self, followers: int, key: str = "followers") -> int:
        """The step limit of a run guiding ``followers`` (k >= 1): max_steps +
        steps_per_follower (k - 1); a ConfigError naming ``key`` beyond MAX_GUIDANCE_STEPS."""
        steps = self.max_steps + self.steps_per_follower * (followers - 1)
        require(steps <= MAX_GUIDANCE_STEPS, key, followers,
                f"a group whose step limit guidance.max_steps + guidance.steps_per_follower "
                f"(k - 1) = {steps} is at most {MAX_GUIDANCE_STEPS}")
        return steps

    def validate(self, key: str = "guidance", world: World | None = None,
                 start_distance: tuple[float, str] | None = None) -> None:
        """Ranges; with the ``world``, the reach radius below the box's side; with
        ``start_distance`` (the least distance of a run's follower start from the destination,
        and what it is), below that too, so that no run starts reached."""
        require(self.max_steps >= 1, f"{key}.max_steps", self.max_steps, "an integer >= 1")
        require(self.max_steps <= MAX_GUIDANCE_STEPS, f"{key}.max_steps", self.max_steps,
                f"an integer in 1..{MAX_GUIDANCE_STEPS} (a planner solve each)")
        require(self.reach_radius > 0, f"{key}.reach_radius", self.reach_radius,
                "a positive distance")
        require(0 <= self.steps_per_follower <= MAX_GUIDANCE_STEPS, f"{key}.steps_per_follower",
                self.steps_per_follower, f"an integer in 0..{MAX_GUIDANCE_STEPS}")
        bounds = []
        if world is not None:
            bounds.append((box_side(world), "the box side"))
        if start_distance is not None:
            bounds.append(start_distance)
        if bounds:
            top = min(b for b, _ in bounds)
            why = " and ".join(f"{what} {b:.4g}" for b, what in bounds)
            shown = np.floor(top * 1e4) / 1e4  # rounded down: every value shown is allowed
            require(self.reach_radius < top, f"{key}.reach_radius", self.reach_radius,
                    f"a distance in (0, {shown:g}) m (below {why}, so that no run starts "
                    "reached)")


MAX_GUIDANCE_STEPS = 10000


@dataclass
class GuideConfig:
    world: World = field(default_factory=World)
    follower: FollowerCost = field(default_factory=FollowerCost)
    leader: LeaderSpec = field(default_factory=LeaderSpec)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    start: StartConfig = field(default_factory=StartConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    bounds: BoundsConfig = field(default_factory=BoundsConfig)  # used by leader=lead only
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    group: GroupSpec = field(default_factory=GroupSpec)  # a group's lead planner (k >= 2)
    out: str = "runs/guide"

    def validate(self, presets: Path | None = None) -> None:
        """Check every key; ``presets`` is the folder of named starts (conf/start by default)."""
        if presets is None:
            from stackguide.base.paths import CONF_DIR

            presets = CONF_DIR / "start"
        self.world.check()
        self.follower.check()
        self.leader.check(world=self.world)
        self.planner.validate(leader=self.leader, world=self.world)
        self.start.validate(self.world, presets=presets)
        self.group.check()
        if self.start.group:
            require(self.planner.kind in GROUP_KINDS or self.leader.uses_lead, "leader.problem",
                    self.leader.problem,
                    f"'lead' (leader=lead) for planner={self.planner.name} to guide a group of "
                    f"{len(self.start.follower_starts)} followers (start.followers): the paper's "
                    "horizon problem plans for one follower")
        start = min(float(self.world.distance_to_target(np.asarray(f[:2], float)))
                    for f in self.start.follower_starts)
        self.guidance.validate(world=self.world, start_distance=(
            start, "the follower's start distance from the destination"))
        self.guidance.steps_for(len(self.start.follower_starts), "start.followers")
        check_output_dir(self.out, "out", "guide")
        if self.planner.kind == "learned":
            path = Path(self.model.path)
            if not (path / "model.json").exists():
                raise ConfigError(f"model.path={self.model.path!r}: expected a saved model "
                                  f"folder (with model.json); train it first or choose another")
            check_model(path, self.planner, self.world)
        self.bounds.margins(self.planner, self.leader)


def check_model(folder: Path, planner: PlannerConfig, world: World) -> None:
    """ModelFileError naming the file unless the model folder's model.json is sound and of the
    planner's learner and fit in the world (read before any work; the tensors are read later)."""
    from stackguide import models

    models.header(folder).check_fits(planner.learner, world, f"planner {planner.name}")
