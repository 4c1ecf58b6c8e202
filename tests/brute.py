"""Brute-force best response, independent of the solver under test.

A 2-D grid over (v, w) picks the best few feasible controls; each is refined by zooming: a
21 x 21 grid over the neighbouring cells, clipped to the control bounds, keeps the best feasible
point and shrinks by 5 each level. Near a constraint boundary the feasible points of each level
approach the boundary geometrically, so after 12 levels the boundary is resolved to ~1e-10. No
structure of the problem (separability, convexity) is used.
"""

import numpy as np

from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, min_distance_moving


def brute_force(world: World, cost: FollowerCost, xf: np.ndarray, xl_next: np.ndarray,
                n_grid: int = 101, n_starts: int = 3, levels: int = 12,
                chunk: int = 40, others: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Best cost and control per row: (B,), (B, 2); +inf / NaN where no grid point is valid.
    ``others`` (B, M, 2, 2): steps [start, end] of other robots his step must keep
    ``world.separation`` from at every instant (``World``'s ``min_distance_moving``, tested
    against a scan of the step in tests/test_swept.py; not the interval geometry under
    test)."""
    best_j = np.full(len(xf), np.inf)
    best_u = np.full((len(xf), 2), np.nan)
    lo, hi = np.array([0.0, -world.w_max]), np.array([world.v_max, world.w_max])
    v = np.linspace(lo[0], hi[0], n_grid)
    w = np.linspace(lo[1], hi[1], n_grid)
    grid = np.stack(np.meshgrid(v, w, indexing="ij"), -1).reshape(-1, 2)
    h0 = (hi - lo) / (n_grid - 1)
    for s in range(0, len(xf), chunk):
        x, xl = xf[s:s + chunk], xl_next[s:s + chunk]
        keep = None if others is None else others[s:s + chunk]
        j = _costs(world, cost, x, xl, np.broadcast_to(grid, (len(x), *grid.shape)), keep)
        for start in np.argsort(j, axis=1)[:, :n_starts].T:
            u = grid[start]
            ju = j[np.arange(len(x)), start]
            h = np.broadcast_to(h0, u.shape).copy()
            for _ in range(levels):
                offs = np.linspace(-2, 2, 21)
                local = np.stack(np.meshgrid(offs, offs, indexing="ij"), -1).reshape(-1, 2)
                cand = np.clip(u[:, None] + local[None] * h[:, None], lo, hi)
                cand = np.concatenate([u[:, None], cand], axis=1)  # keep the incumbent
                jc = _costs(world, cost, x, xl, cand, keep)
                k = np.argmin(jc, axis=1)
                u, ju = cand[np.arange(len(x)), k], jc[np.arange(len(x)), k]
                h = h * 0.2
            better = ju < best_j[s:s + chunk]
            best_j[s:s + chunk][better] = ju[better]
            best_u[s:s + chunk][better] = u[better]
    return best_j, best_u


def _costs(world, cost, x, xl, u, others=None):
    """Costs of controls u (B, G, 2) from x, xl (B, 4); +inf where the next state is invalid
    or, with ``others`` (B, M, 2, 2), where the step comes closer than ``world.separation`` to
    one of theirs at some instant (both moving linearly in time)."""
    g = u.shape[1]
    xb = np.broadcast_to(x[:, None], (len(x), g, 4))
    xlb = np.broadcast_to(xl[:, None], (len(x), g, 4))
    j = cost.evaluate(world, xb, xlb, u)
    p = world.step(xb, u)[..., :2]
    ok = world.is_valid(p)
    if others is not None:
        shape = (len(x), g, others.shape[1], 2)
        gap = min_distance_moving(np.broadcast_to(xb[..., None, :2], shape),
                                  np.broadcast_to(p[..., None, :], shape),
                                  np.broadcast_to(others[:, None, :, 0], shape),
                                  np.broadcast_to(others[:, None, :, 1], shape))  # (B, G, M)
        ok &= (gap >= world.separation).all(axis=-1)
    return np.where(ok, j, np.inf)
