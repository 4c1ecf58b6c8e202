"""The leader's noisy view of the follower under a robustness condition: his position with
Gaussian noise, conditioned on a valid position (she knows he cannot be inside an obstacle)."""

from __future__ import annotations

import numpy as np

from stackguide.sim.world import World

NOISE_TRIES = 100  # draws of one noisy observation before the run stops with an error
NOISE_MIN_ACCEPTANCE = 0.05  # of draws around the destination, checked before a study runs


def noisy_observation(x: np.ndarray, world: World, std: float, rng: np.random.Generator,
                      tries: int = NOISE_TRIES) -> np.ndarray:
    """The follower's state (4,) with N(0, std^2) noise on its position, conditioned on a valid
    position (rejection sampling). RuntimeError when no draw in ``tries`` is valid: the run
    ends as an error row saying so, never with the true state passed off as a noisy one."""
    for _ in range(tries):
        seen = x.copy()
        seen[:2] = x[:2] + std * rng.standard_normal(2)
        if world.is_valid(seen[:2]):
            return seen
    raise RuntimeError(f"no valid noisy observation of the follower at ({x[0]:.3f}, "
                       f"{x[1]:.3f}) in {tries} draws of noise std {std}")


def noise_acceptance(world: World, std: float, draws: int = 4000) -> float:
    """Fraction of N(0, std^2) draws around the destination (a valid position) that are valid
    positions: how often ``noisy_observation`` accepts a draw away from the walls (fixed seed,
    so the check gives the same answer every time)."""
    rng = np.random.default_rng(0)
    points = np.asarray(world.target) + std * rng.standard_normal((draws, 2))
    return float(np.mean(world.is_valid(points)))
