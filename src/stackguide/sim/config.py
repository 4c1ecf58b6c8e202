"""Structured configs of the simulated world and the follower (Hydra merges ``conf/world`` and
``conf/follower`` into them); ``build`` validates and returns the frozen domain object. Each
failure raises ``ConfigError`` naming the full key, the value and what was expected.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from stackguide.base.errors import require
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import Obstacle, World, paper_obstacles

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


def pair(key: str, value: Sequence[float], positive: bool = False) -> tuple[float, float]:
    """The 2-list ``value`` of config key ``key`` as a tuple of finite floats."""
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
    scale: list[float] = field(default_factory=lambda: list(Obstacle.scale))

    @classmethod
    def of(cls, ob: Obstacle) -> ObstacleConfig:
        """The config of an existing obstacle."""
        return cls(list(ob.centre), ob.radius, ob.norm, list(ob.scale))


@dataclass
class WorldConfig:
    """The World's fields as Hydra sets them (lists); its defaults are World's (the paper's)."""

    obstacles: list[ObstacleConfig] = field(
        default_factory=lambda: [ObstacleConfig.of(ob) for ob in paper_obstacles()])
    margin: float = World.margin
    lower: float = World.lower
    upper: float = World.upper
    target: list[float] = field(default_factory=lambda: list(World.target))
    dt: float = World.dt
    v_max: float = World.v_max
    w_max: float = World.w_max

    def build(self, key: str = "world") -> World:
        """Validate and return the World."""
        obstacles = []
        for j, ob in enumerate(self.obstacles):
            k = f"{key}.obstacles[{j}]"
            require(ob.norm in ("l1", "l2", "linf"), f"{k}.norm", ob.norm, "one of l1, l2, linf")
            require(ob.radius > 0, f"{k}.radius", ob.radius, "a positive number")
            obstacles.append(Obstacle(pair(f"{k}.centre", ob.centre), float(ob.radius), ob.norm,
                                      pair(f"{k}.scale", ob.scale, positive=True)))
        require(self.margin >= 0, f"{key}.margin", self.margin, "a number >= 0")
        require(self.lower < self.upper, f"{key}.lower", self.lower,
                f"a number below {key}.upper={self.upper}")
        for name in ("dt", "v_max", "w_max"):
            require(getattr(self, name) > 0, f"{key}.{name}", getattr(self, name),
                    "a positive number")
        world = World(tuple(obstacles), float(self.margin), float(self.lower), float(self.upper),
                      pair(f"{key}.target", self.target), float(self.dt), float(self.v_max),
                      float(self.w_max))
        check_valid_position(world, world.target, f"{key}.target")
        return world


def check_valid_position(world: World, p: ArrayLike, key: str) -> None:
    """ConfigError naming ``key`` unless position p (2,) is in the box and collision-free."""
    p = np.asarray(p, dtype=float)
    require(bool(world.in_box(p)), key, p.tolist(),
            f"a position inside the box [{world.lower}, {world.upper}]^2")
    clear = world.clearance(p)
    if clear.size == 0:  # a world without obstacles
        return
    j = int(np.argmin(clear))
    require(bool(clear[j] >= 0), key, p.tolist(),
            f"a collision-free position (it lies inside obstacle {j + 1} with its margin, "
            f"clearance {clear[j]:.3f})")


@dataclass
class FollowerConfig:
    """FollowerCost's weights as Hydra sets them (lists); its defaults are FollowerCost's."""

    q_leader: list[float] = field(default_factory=lambda: list(FollowerCost.q_leader))
    q_target: list[float] = field(default_factory=lambda: list(FollowerCost.q_target))
    q_align: float = FollowerCost.q_align
    r: list[float] = field(default_factory=lambda: list(FollowerCost.r))

    def build(self, key: str = "follower") -> FollowerCost:
        require(np.isfinite(self.q_align), f"{key}.q_align", self.q_align, "a finite number")
        return FollowerCost(pair(f"{key}.q_leader", self.q_leader),
                            pair(f"{key}.q_target", self.q_target), float(self.q_align),
                            pair(f"{key}.r", self.r))
