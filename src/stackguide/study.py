"""Building blocks of the beyond-the-paper studies: random start pairs, interval estimates,
perturbed followers, and the follower left alone (no guidance)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from stackguide.follower import FollowerCost
from stackguide.world import World


def sample_start_pairs(world: World, n: int, seed: int, leader_radius: float = 2.0,
                       min_goal_distance: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """n random valid start pairs: (leader (n, 3), follower (n, 3)) as [x, y, theta].

    The follower is uniform over valid positions at least ``min_goal_distance`` from the
    target; the leader is uniform over the valid part of the disc of radius ``leader_radius``
    around him; both headings uniform. Deterministic in ``seed`` (rejection sampling in rounds).
    """
    rng = np.random.default_rng([seed, 31])
    follower = np.empty((0, 2))
    while len(follower) < n:
        p = rng.uniform(world.lower, world.upper, (4 * n, 2))
        ok = world.is_valid(p) & (world.distance_to_target(p) >= min_goal_distance)
        follower = np.concatenate([follower, p[ok]])
    follower = follower[:n]
    leader = np.full((n, 2), np.nan)
    todo = np.arange(n)
    while len(todo):
        r = leader_radius * np.sqrt(rng.uniform(0, 1, len(todo)))
        a = rng.uniform(-np.pi, np.pi, len(todo))
        p = follower[todo] + np.column_stack([r * np.cos(a), r * np.sin(a)])
        ok = world.is_valid(p)
        leader[todo[ok]] = p[ok]
        todo = todo[~ok]
    th = rng.uniform(-np.pi, np.pi, (2, n))
    return np.column_stack([leader, th[0]]), np.column_stack([follower, th[1]])


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default): (low, high)."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials**2)) / (1 + z * z / trials)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return float(low), float(high)


def perturbed_cost(cost: FollowerCost, rng: np.random.Generator, low: float = 0.7,
                   high: float = 1.3) -> FollowerCost:
    """The follower's cost with each of Q1, Q2, Q3 and R scaled by its own factor ~ U[low, high]."""
    f = rng.uniform(low, high, 4)
    return replace(cost, q_leader=tuple(f[0] * np.asarray(cost.q_leader)),
                   q_target=tuple(f[1] * np.asarray(cost.q_target)),
                   q_align=float(f[2] * cost.q_align), r=tuple(f[3] * np.asarray(cost.r)))


def without_leader(cost: FollowerCost) -> FollowerCost:
    """The follower's own cost with the leader's terms (distance to her, heading alignment)
    removed: the premise of guidance is that with it alone he does not reach the target."""
    return replace(cost, q_leader=(0.0, 0.0), q_align=0.0)
