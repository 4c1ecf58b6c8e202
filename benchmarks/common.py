"""Helpers shared by the benchmark scripts."""

import time

import numpy as np
from scipy.optimize import minimize

from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World


def best_of(fn, repeats: int = 3) -> float:
    """Smallest wall time of ``repeats`` calls of fn(), in seconds."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def slsqp_multistart(world: World, cost: FollowerCost, xf: np.ndarray, xl_next: np.ndarray):
    """The authors' way to the best response, rebuilt for timing: SLSQP from each collision-free
    point of the 11 x 21 control grid of step 0.2, keeping the best local solution.

    xf, xl_next: (4,). Returns (u (2,), cost) or (None, inf) when no grid point is free.
    """
    v = np.arange(0.0, world.v_max + 1e-9, 0.2)
    w = np.arange(-world.w_max, world.w_max + 1e-9, 0.2)
    grid = np.stack(np.meshgrid(v, w, indexing="ij"), -1).reshape(-1, 2)
    free = world.is_valid(world.step(np.broadcast_to(xf, (len(grid), 4)), grid)[:, :2])

    def f(u):
        return float(cost.evaluate(world, xf[None], xl_next[None], u[None])[0])

    def g(u):
        p = world.step(xf[None], u[None])[0, :2]
        return np.concatenate([world.clearance(p), p - world.lower, world.upper - p])

    best_u, best_j = None, np.inf
    for u0 in grid[free]:
        res = minimize(f, u0, method="SLSQP", constraints=[{"type": "ineq", "fun": g}],
                       bounds=[(0, world.v_max), (-world.w_max, world.w_max)])
        if res.success and g(res.x).min() >= -1e-9 and res.fun < best_j:
            best_u, best_j = res.x, res.fun
    return best_u, best_j
