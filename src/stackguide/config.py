"""Structured configs: the typed schema of every Hydra config group, with validation.

Hydra merges ``conf/`` YAML into these dataclasses, which rejects unknown keys and values of the
wrong type. ``validate`` methods add the range and cross checks a type cannot express; each
failure raises :class:`ConfigError` naming the full key, the value and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stackguide.follower import FollowerCost
from stackguide.io import output_dir_problem, output_problem
from stackguide.world import Obstacle, World


class ConfigError(ValueError):
    """A configuration value is out of range or inconsistent; the message names the key."""


def require(ok: bool, key: str, value: Any, expected: str) -> None:
    """Raise ConfigError('key=value: expected ...') unless ok."""
    if not ok:
        raise ConfigError(f"{key}={value!r}: expected {expected}")


def _pair(key: str, value, positive: bool = False) -> tuple[float, float]:
    require(len(value) == 2, key, list(value), "a list of 2 numbers")
    out = (float(value[0]), float(value[1]))
    require(all(np.isfinite(out)), key, list(value), "finite numbers")
    if positive:
        require(min(out) > 0, key, list(value), "positive numbers")
    return out


@dataclass
class ObstacleConfig:
    centre: list[float] = field(default_factory=lambda: [5.0, 5.0])
    radius: float = 1.0
    norm: str = "l2"
    scale: list[float] = field(default_factory=lambda: [1.0, 1.0])


@dataclass
class WorldConfig:
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    margin: float = 0.1
    lower: float = 0.1
    upper: float = 9.9
    target: list[float] = field(default_factory=lambda: [9.0, 9.0])
    dt: float = 0.2
    v_max: float = 2.0
    w_max: float = 2.0

    def build(self, key: str = "world") -> World:
        """Validate and return the World."""
        obstacles = []
        for j, ob in enumerate(self.obstacles):
            k = f"{key}.obstacles[{j}]"
            require(ob.norm in ("l1", "l2", "linf"), f"{k}.norm", ob.norm, "one of l1, l2, linf")
            require(ob.radius > 0, f"{k}.radius", ob.radius, "a positive number")
            obstacles.append(Obstacle(_pair(f"{k}.centre", ob.centre), float(ob.radius), ob.norm,
                                      _pair(f"{k}.scale", ob.scale, positive=True)))
        require(self.margin >= 0, f"{key}.margin", self.margin, "a number >= 0")
        require(self.lower < self.upper, f"{key}.lower", self.lower,
                f"a number below {key}.upper={self.upper}")
        for name in ("dt", "v_max", "w_max"):
            require(getattr(self, name) > 0, f"{key}.{name}", getattr(self, name),
                    "a positive number")
        world = World(tuple(obstacles), float(self.margin), float(self.lower), float(self.upper),
                      _pair(f"{key}.target", self.target), float(self.dt), float(self.v_max),
                      float(self.w_max))
        check_valid_position(world, world.target, f"{key}.target")
        return world


def check_output(path: str, key: str) -> None:
    """ConfigError naming ``key`` unless ``path`` can be written as an output file."""
    require(bool(path), key, path, "an output path")
    problem = output_problem(path)
    require(problem is None, key, path, f"a writable output path ({problem})")


def check_output_dir(path: str, key: str, stage: str, what: str = "output folder") -> None:
    """ConfigError naming ``key`` unless ``path`` can be written as an output folder of
    ``stage`` (``io.output_dir_problem``: new, empty, or an earlier output of that stage)."""
    require(bool(path), key, path, f"the path of the {what}")
    problem = output_dir_problem(path, stage)
    require(problem is None, key, path, f"a writable {what} ({problem})")


def check_valid_position(world: World, p, key: str) -> None:
    """ConfigError naming ``key`` unless position p (2,) is in the box and collision-free."""
    p = np.asarray(p, dtype=float)
    require(bool(world.in_box(p)), key, p.tolist(),
            f"a position inside the box [{world.lower}, {world.upper}]^2")
    clear = world.clearance(p)
    j = int(np.argmin(clear))
    require(bool(clear[j] >= 0), key, p.tolist(),
            f"a collision-free position (it lies inside obstacle {j + 1} with its margin, "
            f"clearance {clear[j]:.3f})")


@dataclass
class FollowerConfig:
    q_leader: list[float] = field(default_factory=lambda: [10.0, 10.0])
    q_target: list[float] = field(default_factory=lambda: [0.1, 0.1])
    q_align: float = -1.0
    r: list[float] = field(default_factory=lambda: [2.0, 0.05])

    def build(self, key: str = "follower") -> FollowerCost:
        require(np.isfinite(self.q_align), f"{key}.q_align", self.q_align, "a finite number")
        return FollowerCost(_pair(f"{key}.q_leader", self.q_leader),
                            _pair(f"{key}.q_target", self.q_target), float(self.q_align),
                            _pair(f"{key}.r", self.r))


@dataclass
class LeaderDataConfig:
    """How the data stage drives the leader (see ``stackguide.leader``)."""

    goal_fraction: float = 0.5
    lookahead: float = 0.4
    n_directions: int = 36
    turn_gain: float = 0.8
    heading_noise: float = 0.2
    speed_range: list[float] = field(default_factory=lambda: [0.6, 2.0])
    field_spacing: float = 0.05
    field_clearance: float = 0.15

    def validate(self, key: str) -> None:
        require(0.0 <= self.goal_fraction <= 1.0, f"{key}.goal_fraction", self.goal_fraction,
                "a fraction in [0, 1]")
        require(self.n_directions >= 4, f"{key}.n_directions", self.n_directions, "at least 4")
        for name in ("lookahead", "turn_gain", "field_spacing"):
            require(getattr(self, name) > 0, f"{key}.{name}", getattr(self, name),
                    "a positive number")
        require(self.heading_noise >= 0, f"{key}.heading_noise", self.heading_noise, ">= 0")
        require(self.field_clearance >= 0, f"{key}.field_clearance", self.field_clearance, ">= 0")
        lo, hi = _pair(f"{key}.speed_range", self.speed_range)
        require(0 <= lo <= hi, f"{key}.speed_range", list(self.speed_range),
                "0 <= min <= max")


@dataclass
class DataConfig:
    n: int = 10000
    length: int = 30
    seed: int = 0
    out: str = "data/interactions.npz"
    follower_start_half_width: float = 2.0
    leader: LeaderDataConfig = field(default_factory=LeaderDataConfig)

    def validate(self, key: str = "data") -> None:
        require(self.n > 0, f"{key}.n", self.n, "a positive number of trajectories")
        require(self.length > 0, f"{key}.length", self.length, "a positive trajectory length")
        require(self.seed >= 0, f"{key}.seed", self.seed, "a seed >= 0")
        require(self.follower_start_half_width > 0, f"{key}.follower_start_half_width",
                self.follower_start_half_width, "a positive number")
        check_output(self.out, f"{key}.out")
        if Path(self.out).is_file():  # replace an earlier data file only, never another file
            from stackguide.data import data_file_problem

            problem = data_file_problem(self.out)
            require(problem is None, f"{key}.out", self.out,
                    f"a new path or an earlier data file of this project ({problem}); remove it "
                    f"yourself or choose another {key}.out")
        self.leader.validate(f"{key}.leader")


@dataclass
class DataFileConfig:
    """Where a stage reads the interactive trajectories from."""

    path: str = "data/interactions.npz"


@dataclass
class GenerateConfig:
    world: WorldConfig = field(default_factory=WorldConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    data: DataConfig = field(default_factory=DataConfig)

    def validate(self) -> None:
        self.world.build()
        self.follower.build()
        self.data.validate()
