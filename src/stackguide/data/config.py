"""Structured configs of the data stage and of the data file other stages read."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stackguide.base.errors import require, require_memory
from stackguide.base.io import check_output
from stackguide.data.trajectories import data_file_problem, generate_bytes
from stackguide.sim.follower import FollowerCost
from stackguide.sim.leader import DistanceField, LeaderGenerator
from stackguide.sim.world import World, pair

# ---------------------------------------------------------------- checkers shared by the stages
SEED_MAX = 2**32 - 1  # numpy's seeds are 32-bit words: every seed of a config is in [0, 2**32-1]
FIELD_NODES_PER_SIDE = 1000  # the distance field's grid: at most about 1000^2 nodes (~5 s, 0.5 GB)
MAX_DIRECTIONS = 360  # the data leader's look-ahead directions: one per degree at most
MAX_TURN_GAIN = 2.0  # the heading error shrinks by |1 - gain| per step: below 2 it converges


def check_seed(key: str, value: int) -> None:
    """ConfigError naming ``key`` unless ``value`` is a seed in [0, 2**32 - 1]."""
    require(value >= 0, key, value, "a seed >= 0")
    require(value <= SEED_MAX, key, value, f"a seed in [0, {SEED_MAX}] (2**32 - 1)")


def box_side(world: World) -> float:
    """The side of the world's box [lower, upper]^2 (m)."""
    return float(world.upper - world.lower)


def box_diagonal(world: World) -> float:
    """The diagonal of the world's box (m): the longest distance in it."""
    return math.sqrt(2.0) * box_side(world)


def check_world_length(key: str, value: float, world: World, what: str = "a length") -> None:
    """ConfigError naming ``key`` unless the length ``value`` (m) is at most the box's
    diagonal (its sign is checked by the caller)."""
    diag = box_diagonal(world)
    require(value <= diag, key, value,
            f"{what} of at most {diag:.4g} m (the diagonal of the box [{world.lower}, "
            f"{world.upper}]^2)")


def check_field(world: World, key_spacing: str, spacing: float, key_clearance: str | None = None,
                clearance: float = 0.0, per_side: int = FIELD_NODES_PER_SIDE) -> None:
    """ConfigError naming the key at fault unless the distance field (``sim.leader``) of this
    grid ``spacing`` and node ``clearance`` can be computed in the world: the spacing between
    box side / ``per_side`` (at most about per_side^2 nodes) and box side / 10, the grid node
    nearest the destination in the box and at least ``clearance`` from every obstacle (else
    the field is blocked where it starts: every node, or the target). Without
    ``key_clearance`` the field's clearance is 0 and only the spacing can be at fault."""
    side = box_side(world)
    lo, hi = side / per_side, side / 10.0
    require(lo * (1 - 1e-9) <= spacing <= hi * (1 + 1e-9), key_spacing, spacing,
            f"a grid spacing in [{lo:.4g}, {hi:.4g}] m (between 1/{per_side} and 1/10 of the "
            f"box side {side:.4g} m: at most about {per_side}^2 grid nodes)")
    node = np.round(np.asarray(world.target, dtype=float) / spacing) * spacing
    clear = float(world.min_clearance(node)) if bool(world.in_box(node)) else -math.inf
    where = f"the grid node nearest the destination, ({node[0]:.4g}, {node[1]:.4g})"
    require(clear >= 0, key_spacing, spacing, f"a grid spacing whose node nearest the "
            f"destination is a valid position ({where} is inside an obstacle's margin or "
            "outside the box)")
    if key_clearance is not None:
        top = min(clear, box_diagonal(world))
        shown = math.floor(top * 1e4) / 1e4  # rounded down: every value shown is allowed
        require(0 <= clearance <= top, key_clearance, clearance,
                f"a clearance in [0, {shown:g}] m (a larger one blocks {where}, where the "
                "field starts)")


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

    def generator(self, world: World) -> LeaderGenerator:
        """The leader generator these settings describe, in ``world``."""
        field = DistanceField.compute(world, self.field_spacing, self.field_clearance)
        return LeaderGenerator(world, field, self.lookahead, self.n_directions, self.turn_gain,
                               self.heading_noise, tuple(self.speed_range))

    def validate(self, key: str, world: World | None = None, n: int = 1) -> None:
        """Ranges; with the ``world``, its lengths, speeds and the distance field's grid too;
        ``n``: the trajectories the leaders of one batch drive (for the look-ahead's memory)."""
        world = World() if world is None else world
        require(0.0 <= self.goal_fraction <= 1.0, f"{key}.goal_fraction", self.goal_fraction,
                "a fraction in [0, 1]")
        require(self.n_directions >= 4, f"{key}.n_directions", self.n_directions, "at least 4")
        require(self.n_directions <= MAX_DIRECTIONS, f"{key}.n_directions", self.n_directions,
                f"an integer in 4..{MAX_DIRECTIONS} (one look-ahead direction per degree at most)")
        # the look-ahead probes (n, n_directions, 2) and ~8 temporaries of their size
        require_memory(16.0 * 8 * n * self.n_directions, f"{key}.n_directions",
                       self.n_directions, f"the look-ahead of {n} leaders in "
                       f"{self.n_directions} directions")
        for name in ("lookahead", "turn_gain", "field_spacing"):
            require(getattr(self, name) > 0, f"{key}.{name}", getattr(self, name),
                    "a positive number")
        check_world_length(f"{key}.lookahead", self.lookahead, world, "a look-ahead distance")
        require(self.turn_gain < MAX_TURN_GAIN, f"{key}.turn_gain", self.turn_gain,
                f"a gain in (0, {MAX_TURN_GAIN:g}) (the share of the heading error turned in "
                "one step: from 2 on each turn overshoots by at least the error)")
        require(self.heading_noise >= 0, f"{key}.heading_noise", self.heading_noise, ">= 0")
        require(self.heading_noise <= math.pi, f"{key}.heading_noise", self.heading_noise,
                "a standard deviation in [0, pi] rad")
        require(self.field_clearance >= 0, f"{key}.field_clearance", self.field_clearance, ">= 0")
        check_field(world, f"{key}.field_spacing", self.field_spacing,
                    f"{key}.field_clearance", self.field_clearance)
        lo, hi = pair(f"{key}.speed_range", self.speed_range)
        require(0 <= lo <= hi, f"{key}.speed_range", list(self.speed_range),
                "0 <= min <= max")
        require(hi <= world.v_max, f"{key}.speed_range", list(self.speed_range),
                f"0 <= min <= max <= world.v_max={world.v_max} (the leader's top speed)")


@dataclass
class DataConfig:
    n: int = 10000
    length: int = 30
    seed: int = 0
    out: str = "data/interactions.npz"
    follower_start_half_width: float = 2.0
    leader: LeaderDataConfig = field(default_factory=LeaderDataConfig)

    def validate(self, key: str = "data", world: World | None = None) -> None:
        world = World() if world is None else world
        require(self.n > 0, f"{key}.n", self.n, "a positive number of trajectories")
        require(self.length > 0, f"{key}.length", self.length, "a positive trajectory length")
        check_seed(f"{key}.seed", self.seed)
        require_memory(generate_bytes(self.n, self.length), f"{key}.n", self.n,
                       f"{self.n} trajectories of {self.length} steps")
        require(self.follower_start_half_width > 0, f"{key}.follower_start_half_width",
                self.follower_start_half_width, "a positive number")
        side = box_side(world)
        require(self.follower_start_half_width <= side, f"{key}.follower_start_half_width",
                self.follower_start_half_width, f"a half width in (0, {side:.4g}] m (the box "
                "side: a wider square around the leader holds no more of the box)")
        check_output(self.out, f"{key}.out")
        if Path(self.out).is_file():  # replace an earlier data file only, never another file
            problem = data_file_problem(self.out)
            require(problem is None, f"{key}.out", self.out,
                    f"a new path or an earlier data file of this project ({problem}); remove it "
                    f"yourself or choose another {key}.out")
        self.leader.validate(f"{key}.leader", world, self.n)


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
        self.data.validate(world=self.world)
