"""Leader trajectory generators for the data stage: random feasible controls and goal-directed
paths steered by one distance field computed from the (fixed) target. The same field, made
continuous and smooth (``DistanceField.smooth_sym``), is the planners' optional geodesic
target cost.

Both keep every leader state valid: the speed is capped by the largest collision-free step along
the heading (``World.max_free_step``), so each straight Euler step stays in the free space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from stackguide.base.errors import StageError
from stackguide.sim.world import World

if TYPE_CHECKING:
    import casadi as ca

# Grid offsets of the 16-neighbourhood: the 8 king moves and the 8 knight moves; the knight moves
# make the grid distance far closer to Euclidean than 8-connectivity alone.
_OFFSETS = np.array([(1, 0), (0, 1), (1, 1), (1, -1), (1, 2), (2, 1), (2, -1), (1, -2)])


# Beyond the box on each side (m), so the grid has nodes outside every wall and the
# interpolation at a wall reads nodes on both sides of it: the paper's box [0.1, 9.9] gets the
# grid over [0, 10] at the spacings 0.05 and 0.1.
_GRID_PAD = 0.1


def grid_range(world: World, spacing: float) -> tuple[int, int]:
    """Indices (i_lo, i_hi) of the grid nodes ``i h`` (h = ``spacing``) that cover the box
    ``[lower - pad, upper + pad]`` on both axes; the nodes are multiples of h so that a box
    and a spacing give the same grid wherever the box lies."""
    lo = math.floor((world.lower - _GRID_PAD) / spacing + 1e-9)
    hi = math.ceil((world.upper + _GRID_PAD) / spacing - 1e-9)
    return lo, hi


@dataclass(frozen=True)
class DistanceField:
    """Shortest free-space path length to the target on a square grid over the world's box.

    ``values[i, j]`` is the distance at position ``origin + (i h, j h)``; blocked or
    unreachable nodes hold ``blocked_value`` so interpolation near obstacles rises steeply.
    """

    values: np.ndarray  # (G, G)
    spacing: float
    blocked_value: float
    origin: float = 0.0  # m, the first node's coordinate on both axes

    @classmethod
    def compute(cls, world: World, spacing: float = 0.05,
                clearance: float = 0.15) -> DistanceField:
        """One Dijkstra pass from the target over nodes with clearance >= ``clearance``."""
        i_lo, i_hi = grid_range(world, spacing)
        n = i_hi - i_lo + 1
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        pts = (np.stack([ii, jj], axis=-1) + i_lo) * spacing
        free = world.in_box(pts) & (world.min_clearance(pts) >= clearance)
        flat_pts, flat_free = pts.reshape(-1, 2), free.ravel()
        i, j = ii.ravel(), jj.ravel()
        rows, cols, costs = [], [], []
        for di, dj in _OFFSETS:
            i2, j2 = i + di, j + dj
            inside = (i2 >= 0) & (i2 < n) & (j2 >= 0) & (j2 < n)
            a, b = (i * n + j)[inside], (i2 * n + j2)[inside]
            ok = flat_free[a] & flat_free[b]
            for frac in (0.25, 0.5, 0.75):  # the segment between the nodes must be free too
                mid = flat_pts[a] + frac * (flat_pts[b] - flat_pts[a])
                ok &= world.in_box(mid) & (world.min_clearance(mid) >= clearance)
            rows.append(a[ok])
            cols.append(b[ok])
            costs.append(np.full(ok.sum(), spacing * np.hypot(di, dj)))
        graph = coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(n * n, n * n)).tocsr()
        tx, ty = (round(c / spacing) - i_lo for c in world.target)
        if not free[tx, ty]:
            raise StageError(f"world.target={list(world.target)}: its nearest node of the "
                             f"distance field's {spacing:g} m grid is within {clearance:g} m "
                             "of an obstacle or outside the box; move the target or lower "
                             "the field's clearance")
        dist = dijkstra(graph, directed=False, indices=tx * n + ty).reshape(n, n)
        blocked = 2.0 * float(np.nanmax(np.where(np.isfinite(dist), dist, 0.0))) + 10.0
        return cls(np.where(np.isfinite(dist), dist, blocked), spacing, blocked,
                   i_lo * spacing)

    @property
    def nodes(self) -> np.ndarray:
        """Coordinates (G,) of the grid nodes on either axis (m)."""
        return self.origin + np.arange(self.values.shape[0]) * self.spacing

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """Bilinear interpolation at positions p (..., 2) -> (...); outside the grid: blocked."""
        g = (p - self.origin) / self.spacing
        n = self.values.shape[0]
        i0 = np.clip(np.floor(g[..., 0]).astype(int), 0, n - 2)
        j0 = np.clip(np.floor(g[..., 1]).astype(int), 0, n - 2)
        fx, fy = g[..., 0] - i0, g[..., 1] - j0
        v = self.values
        out = ((1 - fx) * (1 - fy) * v[i0, j0] + fx * (1 - fy) * v[i0 + 1, j0]
               + (1 - fx) * fy * v[i0, j0 + 1] + fx * fy * v[i0 + 1, j0 + 1])
        outside = (g[..., 0] < 0) | (g[..., 0] > n - 1) | (g[..., 1] < 0) | (g[..., 1] > n - 1)
        return np.where(outside, self.blocked_value, out)

    def filled(self) -> np.ndarray:
        """The values (G, G) with each blocked node set to the value of its nearest free node
        plus the distance to that node: continuous everywhere, so an interpolant of it has no
        cliff at the obstacles (which the planners keep clear of by constraints anyway)."""
        from scipy import ndimage

        blocked = self.values >= self.blocked_value
        gap, (i, j) = ndimage.distance_transform_edt(blocked, return_distances=True,
                                                     return_indices=True)
        return np.where(blocked, self.values[i, j] + gap * self.spacing, self.values)

    def smooth_sym(self) -> ca.Function:
        """casadi Function p (2, 1) -> (1, 1): the cubic B-spline through ``filled()``, twice
        continuously differentiable, for gradient-based planners."""
        import casadi as ca

        grid = list(self.nodes)
        return ca.interpolant("geodesic", "bspline", [grid, grid],
                              self.filled().ravel(order="F"))


@dataclass(frozen=True)
class LeaderGenerator:
    """Batched leader controls: random feasible, or goal-directed along the distance field.

    goal-directed leaders look ``lookahead`` ahead in ``n_directions`` directions, aim at the
    one with the smallest distance-to-target (perturbed by ``heading_noise`` radians), turn
    toward it with gain ``turn_gain`` and drive at a per-trajectory nominal speed drawn in
    ``speed_range``, slowed when misaligned and capped by the free step and by the target.
    """

    world: World
    field: DistanceField
    lookahead: float = 0.4
    n_directions: int = 36
    turn_gain: float = 0.8
    heading_noise: float = 0.2
    speed_range: tuple[float, float] = (0.6, 2.0)

    def nominal_speeds(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Per-trajectory cruise speeds (n,)."""
        return rng.uniform(*self.speed_range, size=n)

    def controls(self, x: np.ndarray, goal_directed: np.ndarray, cruise: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
        """Controls (B, 2) for leaders at states x (B, 4); goal_directed, cruise: (B,)."""
        w_world = self.world
        v_free = w_world.max_free_step(x[:, :2], w_world.dt * x[:, 2:], w_world.v_max)
        # random feasible controls (drawn for every row so the random stream is fixed)
        v_rand = rng.uniform(0.0, 1.0, len(x)) * v_free
        w_rand = rng.uniform(-w_world.w_max, w_world.w_max, len(x))
        noise = rng.normal(0.0, self.heading_noise, len(x))
        # goal-directed: the look-ahead direction that descends the distance field most
        angles = np.linspace(-np.pi, np.pi, self.n_directions, endpoint=False)
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (K, 2)
        probe = x[:, None, :2] + self.lookahead * dirs[None]
        best = np.argmin(self.field(probe), axis=1)
        desired = angles[best] + noise
        heading = np.arctan2(x[:, 3], x[:, 2])
        err = np.angle(np.exp(1j * (desired - heading)))
        w_goal = np.clip(self.turn_gain * err / w_world.dt, -w_world.w_max, w_world.w_max)
        to_target = w_world.distance_to_target(x[:, :2])
        v_goal = cruise * np.clip(np.cos(err), 0.0, None) ** 2
        v_goal = np.minimum(np.minimum(v_goal, to_target / w_world.dt), v_free)
        return np.where(goal_directed[:, None], np.stack([v_goal, w_goal], -1),
                        np.stack([v_rand, w_rand], -1))


def sample_valid_positions(world: World, n: int, rng: np.random.Generator,
                           centre: np.ndarray | None = None, half_width: float | None = None,
                           max_rounds: int = 1000) -> np.ndarray:
    """n valid positions (n, 2), uniform over the box or over squares around ``centre`` (n, 2).

    Rejection sampling in rounds over the rows still missing, so the result depends only on the
    seed. Raises StageError (a world or square the user chose) if some square holds no valid
    position after ``max_rounds`` rounds.
    """
    out = np.full((n, 2), np.nan)
    todo = np.arange(n)
    for _ in range(max_rounds):
        if centre is None:
            cand = rng.uniform(world.lower, world.upper, size=(len(todo), 2))
        else:
            cand = centre[todo] + rng.uniform(-half_width, half_width, size=(len(todo), 2))
        ok = world.is_valid(cand)
        out[todo[ok]] = cand[ok]
        todo = todo[~ok]
        if not len(todo):
            return out
    raise StageError(f"{len(todo)} of {n} start squares hold no valid position after "
                     f"{max_rounds} rounds of rejection sampling (check world.obstacles and "
                     "data.follower_start_half_width)")
