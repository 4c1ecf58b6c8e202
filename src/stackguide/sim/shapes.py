"""Smooth stand-ins for the obstacles' clearance, for gradient-based planners.

The l_inf rectangle and the l1 diamond have kinks (corners, and the diagonals of their
clearance functions), which derivative-based solvers handle badly. In the obstacle's scaled
coordinates ``z = diag(1/sx, 1/sy)(p - centre)`` both are l_inf balls: the rectangle directly,
the diamond in 45-degree rotated coordinates ``y = (z1 + z2, z1 - z2)`` (``|z1| + |z2| =
max(|y1|, |y2|)``). For an even order ``k`` the p-norm sandwiches the l_inf norm,

    ||y||_inf  <=  ||y||_k = (y1^k + y2^k)^(1/k)  <=  2^(1/k) ||y||_inf,

which gives two smooth clearances with opposite guarantees (``R = radius + margin``):

* ``outer``: ``||y||_k / 2^(1/k) - R <= c(p)``. Its obstacle region contains the true one, so a
  position it calls free is free (the leader's safety constraint). At the face centres it keeps
  an extra ``R (2^(1/k) - 1)`` in scaled units (4.4 % of R at k = 16).
* ``inner``: ``||y||_k - R >= c(p)``. Its obstacle region lies inside the true one, so every
  truly free position is free for it too (the domain of the follower's log barrier in the
  model-based planner must hold every position the real follower can occupy).

Circles (l2) are smooth away from their centre and are used exactly by both. Collisions are
always judged by the exact clearance of ``stackguide.world``.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from stackguide.sim.backend import CASADI, NUMPY, Backend, Sym, Value
from stackguide.sim.world import Obstacle, World

Side = Literal["outer", "inner"]


def _check(order: int, side: str) -> None:
    if order < 2 or order % 2:
        raise ValueError(f"stand-in order must be an even integer >= 2, got {order}")
    if side not in ("outer", "inner"):
        raise ValueError(f"stand-in side must be 'outer' or 'inner', got {side!r}")


def smooth_clearance(world: World, p: np.ndarray, order: int, side: Side) -> np.ndarray:
    """Smooth clearance of positions p (..., 2) to every obstacle: (..., M), margin included."""
    _check(order, side)
    p = np.asarray(p, dtype=float)
    return np.stack([_clearance(p[..., 0], p[..., 1], ob, world.margin, order, side, NUMPY)
                     for ob in world.obstacles], -1)


def smooth_clearance_sym(world: World, p: Sym, order: int, side: Side) -> Sym:
    """The same in casadi: p (2, 1) -> (M, 1)."""
    _check(order, side)
    return ca.vertcat(*[_clearance(p[0], p[1], ob, world.margin, order, side, CASADI)
                        for ob in world.obstacles])


def _clearance(px: Value, py: Value, ob: Obstacle, margin: float, order: int, side: str,
               b: Backend) -> Value:
    """One expression for numpy arrays and casadi symbols alike (only + - * / ** and b.sqrt)."""
    z1 = (px - ob.centre[0]) / ob.scale[0]
    z2 = (py - ob.centre[1]) / ob.scale[1]
    big = ob.radius + margin
    if ob.norm == "l2":
        return b.sqrt(z1 * z1 + z2 * z2) - big
    if ob.norm == "l1":
        z1, z2 = z1 + z2, z1 - z2
    norm = (z1**order + z2**order) ** (1.0 / order)
    return (norm if side == "inner" else norm / 2.0 ** (1.0 / order)) - big
