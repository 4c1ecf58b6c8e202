"""Structured configs of the data stage and of the data file other stages read."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from stackguide.base.errors import require, require_memory
from stackguide.base.io import check_output
from stackguide.data.trajectories import data_file_problem, generate_bytes
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, pair


@dataclass
class LeaderDataConfig:
    """How the data stage drives the leader (see ``stackguide.sim.leader``)."""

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
        lo, hi = pair(f"{key}.speed_range", self.speed_range)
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
        require_memory(generate_bytes(self.n, self.length), f"{key}.n", self.n,
                       f"{self.n} trajectories of {self.length} steps")
        require(self.follower_start_half_width > 0, f"{key}.follower_start_half_width",
                self.follower_start_half_width, "a positive number")
        check_output(self.out, f"{key}.out")
        if Path(self.out).is_file():  # replace an earlier data file only, never another file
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
    world: World = field(default_factory=World)
    follower: FollowerCost = field(default_factory=FollowerCost)
    data: DataConfig = field(default_factory=DataConfig)

    def validate(self) -> None:
        self.world.check()
        self.follower.check()
        self.data.validate()
