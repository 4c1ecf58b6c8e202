"""Building blocks of the beyond-the-paper studies: random start pairs and start sets of a
group, interval estimates, perturbed followers, and the follower left alone (no guidance).

Two start sets, both deterministic in their seed and drawn by bounded rejection sampling (an
impossible request raises a ConfigError naming the key instead of looping):

* ``hard`` (:func:`sample_start_pairs`): the leader anywhere in a disc around the follower, both
  headings uniform, so she often starts facing away from the destination or behind him;
* ``paper_like`` (:func:`sample_paper_like_pairs`): like the paper's starts, the leader close to
  him (distance in [0.6, 1.1]) and heading roughly to the destination (within 65 degrees).

For the same seed and ``min_goal_distance`` both sets put the follower at the same positions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from stackguide.base.errors import ConfigError
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

MAX_ROUNDS = 200  # rounds of rejection sampling before a request is judged impossible


def _followers(world: World, rng: np.random.Generator, n: int, min_goal_distance: float,
               key: str, max_rounds: int) -> np.ndarray:
    """n positions (n, 2) uniform over the valid ones at least min_goal_distance from the
    target, drawn in rounds of 4n candidates (at most ``max_rounds`` rounds)."""
    follower = np.empty((0, 2))
    for _ in range(max_rounds):
        if len(follower) >= n:
            break
        p = rng.uniform(world.lower, world.upper, (4 * n, 2))
        ok = world.is_valid(p) & (world.distance_to_target(p) >= min_goal_distance)
        follower = np.concatenate([follower, p[ok]])
    if len(follower) < n:
        raise ConfigError(
            f"{key}.min_goal_distance={min_goal_distance!r}: expected a distance that leaves "
            f"valid follower positions (only {len(follower)} of {n} found in "
            f"{max_rounds * 4 * n} uniform draws)")
    return follower[:n]


def _leaders_around(world: World, rng: np.random.Generator, follower: np.ndarray,
                    offsets: Callable[[int], np.ndarray], what: str,
                    max_rounds: int) -> np.ndarray:
    """A valid position (n, 2) at least ``world.separation`` from each follower position
    (n, 2): follower + offsets(m) (m, 2) redrawn for the others, at most ``max_rounds`` rounds
    (``what`` names the key)."""
    n = len(follower)
    leader = np.full((n, 2), np.nan)
    todo = np.arange(n)
    for _ in range(max_rounds):
        if not len(todo):
            break
        step = offsets(len(todo))
        p = follower[todo] + step
        ok = world.is_valid(p) & (np.hypot(step[:, 0], step[:, 1]) >= world.separation)
        leader[todo[ok]] = p[ok]
        todo = todo[~ok]
    if len(todo):
        f = follower[todo[0]].round(3).tolist()
        raise ConfigError(f"{what}: expected a range that leaves a valid leader position near "
                          f"every follower (none found for {len(todo)} of {n}, e.g. the "
                          f"follower at {f}, in {max_rounds} rounds)")
    return leader


def sample_start_pairs(world: World, n: int, seed: int, leader_radius: float = 2.0,
                       min_goal_distance: float = 2.0, key: str = "starts",
                       max_rounds: int = MAX_ROUNDS) -> tuple[np.ndarray, np.ndarray]:
    """The ``hard`` set: n random valid start pairs, (leader (n, 3), follower (n, 3)) as
    [x, y, theta] (workspace units, radians in [-pi, pi)).

    The follower is uniform over valid positions at least ``min_goal_distance`` from the
    target; the leader is uniform over the valid part of the disc of radius ``leader_radius``
    around him; both headings uniform. Deterministic in ``seed`` (rejection sampling in rounds,
    at most ``max_rounds``; ConfigError naming ``<key>.<parameter>`` when a request cannot be
    met). The draws are those of the original sampler, byte for byte.
    """
    rng = np.random.default_rng([seed, 31])
    follower = _followers(world, rng, n, min_goal_distance, key, max_rounds)

    def disc(m: int) -> np.ndarray:
        r = leader_radius * np.sqrt(rng.uniform(0, 1, m))
        a = rng.uniform(-np.pi, np.pi, m)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    leader = _leaders_around(world, rng, follower, disc,
                             f"{key}.leader_radius={leader_radius!r}", max_rounds)
    th = rng.uniform(-np.pi, np.pi, (2, n))
    return np.column_stack([leader, th[0]]), np.column_stack([follower, th[1]])


def sample_paper_like_pairs(world: World, n: int, seed: int,
                            leader_distance: tuple[float, float] = (0.6, 1.1),
                            heading_offset_deg: float = 65.0, min_goal_distance: float = 2.0,
                            key: str = "starts", max_rounds: int = MAX_ROUNDS,
                            ) -> tuple[np.ndarray, np.ndarray]:
    """The ``paper_like`` set: n random valid start pairs like the paper's, (leader (n, 3),
    follower (n, 3)) as [x, y, theta] (workspace units, radians in [-pi, pi)).

    The follower is uniform over valid positions at least ``min_goal_distance`` from the target
    (the same positions as :func:`sample_start_pairs` for the same seed), his heading uniform;
    the leader at a distance ~ U[leader_distance] from him in a direction ~ U[-pi, pi),
    redrawn until valid; her heading the bearing from her position to the target plus an
    offset ~ U[-heading_offset_deg, heading_offset_deg] degrees. Deterministic in ``seed``;
    bounded like :func:`sample_start_pairs`.
    """
    lo, hi = float(leader_distance[0]), float(leader_distance[1])
    rng = np.random.default_rng([seed, 31])
    follower = _followers(world, rng, n, min_goal_distance, key, max_rounds)

    def ring(m: int) -> np.ndarray:
        r = rng.uniform(lo, hi, m)
        a = rng.uniform(-np.pi, np.pi, m)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    leader = _leaders_around(world, rng, follower, ring,
                             f"{key}.leader_distance={[lo, hi]!r}", max_rounds)
    to_goal = np.asarray(world.target) - leader
    bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0])
    offset = np.deg2rad(rng.uniform(-heading_offset_deg, heading_offset_deg, n))
    th_leader = wrap_angle(bearing + offset)
    th_follower = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([leader, th_leader]), np.column_stack([follower, th_follower])


def sample_group_starts(world: World, k: int, n: int, seed: int, radius: float = 2.5,
                        min_apart: float = 0.5, min_goal_distance: float = 2.0,
                        key: str = "starts", max_rounds: int = MAX_ROUNDS,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """n random start sets of a leader and a group of k followers, (leader (n, 3), followers
    (n, k, 3)) as [x, y, theta] (workspace units, radians in [-pi, pi)).

    The leader uniform over valid positions; each follower uniform over the valid part of the
    disc of radius ``radius`` around her, at least ``min_apart`` from her and from the
    followers drawn before him and at least ``min_goal_distance`` from the target; all headings
    uniform. Deterministic in ``seed`` (a stream of its own, apart from the pairs' sets);
    each set's leader is redrawn when no group fits around her in ``max_rounds`` rounds of
    draws, and a ConfigError naming ``<key>.radius`` says when none fits at all."""
    rng = np.random.default_rng([seed, 47, k])
    leaders, groups = np.empty((n, 2)), np.empty((n, k, 2))
    for i in range(n):
        for _ in range(max_rounds):
            leader = rng.uniform(world.lower, world.upper, 2)
            if not world.is_valid(leader):
                continue
            group = _group_around(world, rng, leader, k, radius, min_apart, min_goal_distance,
                                  max_rounds)
            if group is not None:
                leaders[i], groups[i] = leader, group
                break
        else:
            raise ConfigError(
                f"{key}.radius={radius!r}: expected a disc that fits {k} followers at least "
                f"{min_apart:g} m apart and {min_goal_distance:g} m from the destination "
                f"(none found for start set {i} in {max_rounds} leaders)")
    th = rng.uniform(-np.pi, np.pi, (n, k + 1))
    return (np.column_stack([leaders, th[:, 0]]),
            np.concatenate([groups, th[:, 1:, None]], axis=-1))


def _group_around(world: World, rng: np.random.Generator, leader: np.ndarray, k: int,
                  radius: float, min_apart: float, min_goal_distance: float,
                  max_rounds: int) -> np.ndarray | None:
    """k follower positions (k, 2) around the leader (2,) by the rules of
    ``sample_group_starts``, drawn in rounds of 8 candidates; None when a follower finds no
    place in ``max_rounds`` rounds."""
    placed = [leader]
    for _ in range(k):
        for _ in range(max_rounds):
            r = radius * np.sqrt(rng.uniform(0, 1, 8))
            a = rng.uniform(-np.pi, np.pi, 8)
            p = leader + np.column_stack([r * np.cos(a), r * np.sin(a)])
            apart = np.linalg.norm(p[:, None] - np.asarray(placed)[None], axis=-1).min(axis=1)
            ok = (world.is_valid(p) & (apart >= min_apart)
                  & (world.distance_to_target(p) >= min_goal_distance))
            if ok.any():
                placed.append(p[np.argmax(ok)])
                break
        else:
            return None
    return np.asarray(placed[1:])


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (radians, any shape) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def wilson_interval(successes: int, trials: int,
                    confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion: (low, high), scipy's
    ``binomtest(k, n).proportion_ci(method="wilson")``; (0, 1) without trials."""
    # scipy.stats costs ~0.8 s to import, and only the campaigns' summaries need it
    from scipy.stats import binomtest

    if trials == 0:
        return 0.0, 1.0
    ci = binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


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
