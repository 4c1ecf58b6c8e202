"""The myopic follower: his cost and his exact, batched best response.

Each step the follower minimises, over u = [v, w] in [0, v_max] x [-w_max, w_max],

    J^F = ||p' - pL'||^2_Q1 + ||p' - target||^2_Q2 + Q3 <dL', d'> + R_v v^2 + R_w w^2

subject to p' valid (in the box, clearance >= 0), where ' is the next step and pL', dL' the
leader's announced next position and heading. With Euler dynamics p' = p + dt v d depends on v
only and d' = rot(w dt) d on w only, so the problem splits exactly into

* v: a quadratic a v^2 + b v on the valid part of the ray p + dt v d, a finite union of closed
  intervals whose ends are computed in closed form (``World.ray_free_intervals``); its minimum is
  at an interval end or at the vertex;
* w: f(w) = Q3 (alpha cos(w dt) + beta sin(w dt)) + R_w w^2 on a box, no constraint. Between
  consecutive zeros of f'' (closed form, arccos) f' is monotone, so every stationary point is
  bracketed and found by safeguarded Newton; the minimum is at one of them or at an end.

Both parts enumerate every candidate of the global optimum, so the result is exact for any real
weights (convexity is never assumed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stackguide.base.errors import require
from stackguide.base.frozen import freeze
from stackguide.base.lazy import lazy_module
from stackguide.sim.backend import CASADI, NUMPY, Backend, Sym, Value
from stackguide.sim.world import World, pair, unicycle

compiled = lazy_module("stackguide.sim.compiled")  # numba: imported at first use

# Candidates that lie on a constraint boundary are moved this far (in v units, relative) into the
# valid side, so the returned next position is valid in floating point; it costs < 1e-7 in J^F.
BOUNDARY_BACKOFF = 1e-9


@dataclass(frozen=True)
class FollowerCost:
    """Weights of the follower's cost; Q1, Q2 and R are diagonals, Q3 a scalar. The defaults
    are the paper's; Hydra merges ``conf/follower`` into it (key ``follower``)."""

    q_leader: tuple[float, float] = (10.0, 10.0)
    q_target: tuple[float, float] = (0.1, 0.1)
    q_align: float = -1.0
    r: tuple[float, float] = (2.0, 0.05)

    def __post_init__(self) -> None:
        freeze(self)

    def check(self, key: str = "follower") -> None:
        """ConfigError naming the full key unless every weight is finite (pairs of 2)."""
        for name in ("q_leader", "q_target", "r"):
            pair(f"{key}.{name}", getattr(self, name))
        require(np.isfinite(self.q_align), f"{key}.q_align", self.q_align, "a finite number")

    def evaluate(self, world: World, xf: np.ndarray, xl_next: np.ndarray,
                 u: np.ndarray) -> np.ndarray:
        """J^F of controls u (..., 2) from states xf (..., 4) against the leader's next states
        xl_next (..., 4): (...)."""
        b = NUMPY
        return self.formula(world, b.split(xf), b.split(xl_next), b.split(u), b)

    def evaluate_sym(self, world: World, xf: Sym, xl_next: Sym, u: Sym) -> Sym:
        """The same in casadi: xf (4, 1), xl_next (4, 1), u (2, 1) -> scalar."""
        b = CASADI
        return self.formula(world, b.split(xf), b.split(xl_next), b.split(u), b)

    def formula(self, world: World, xf: list, xl_next: list, u: list, b: Backend) -> Value:
        """J^F on vector components (``sim.backend``), for numpy and casadi alike."""
        px, py, c, s = unicycle(xf, u, world.dt, b)
        (q1x, q1y), (q2x, q2y), (rv, rw) = self.q_leader, self.q_target, self.r
        dlx, dly = px - xl_next[0], py - xl_next[1]
        dtx, dty = px - world.target[0], py - world.target[1]
        return ((dlx * q1x * dlx + dly * q1y * dly)
                + (dtx * q2x * dtx + dty * q2y * dty)
                + self.q_align * (xl_next[2] * c + xl_next[3] * s)
                + (u[0] * rv * u[0] + u[1] * rw * u[1]))


def best_response(xf: np.ndarray, xl_next: np.ndarray, cost: FollowerCost | None = None,
                  world: World | None = None, others: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The follower's globally optimal control against the leader's next state.

    xf, xl_next: (B, 4). Returns ``(u, feasible)``: u (B, 2), NaN in rows where no control keeps
    the follower valid, and ``feasible`` (B,) bool. From a valid state v = 0 is always valid.
    ``others`` (B, M, 2, 2): the steps of other robots [m], others[:, m] = [start, end] (equal
    for one standing still; NaN rows ignored), the rest of a group (``group_response``): his
    step must also keep ``world.separation`` from each at every instant, all moving linearly
    in time; then v = 0 is valid only where standing keeps it. None: the paper's follower,
    with no such constraint.
    """
    cost = FollowerCost() if cost is None else cost
    world = World() if world is None else world
    xf = np.asarray(xf, dtype=float)
    xl_next = np.asarray(xl_next, dtype=float)
    if xf.ndim != 2 or xf.shape[1] != 4 or xl_next.shape != xf.shape:
        raise ValueError(f"best_response expects xf and xl_next of shape (B, 4), got "
                         f"{xf.shape} and {xl_next.shape}")
    if others is not None:
        others = np.asarray(others, dtype=float)
        if others.ndim != 4 or others.shape[0] != len(xf) or others.shape[2:] != (2, 2):
            raise ValueError(f"best_response expects others of shape ({len(xf)}, M, 2, 2), "
                             f"got {others.shape}")
    v, feasible = _best_speed(xf, xl_next, cost, world, others)
    w = _best_turn(xf, xl_next, cost, world)
    u = np.stack([v, w], axis=-1)
    u[~feasible] = np.nan
    return u, feasible


def _best_speed(xf: np.ndarray, xl_next: np.ndarray, cost: FollowerCost, world: World,
                others: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimiser of the v-part over the valid speeds, also keeping ``world.separation``
    from the steps ``others`` (B, M, 2, 2) when given. -> v (B,), feasible (B,)."""
    p, e = xf[:, :2], world.dt * xf[:, 2:]  # p' = p + v e
    q1, q2 = np.asarray(cost.q_leader), np.asarray(cost.q_target)
    a = e**2 @ (q1 + q2) + cost.r[0]
    b = 2.0 * (e * (q1 * (p - xl_next[:, :2]) + q2 * (p - np.asarray(world.target)))).sum(-1)
    if others is None:  # the paper's follower: no separation intervals
        sep_lo = sep_hi = np.empty((len(p), 0))
        others = np.empty((len(p), 0, 2, 2))
    else:
        sep_lo, sep_hi = _near_intervals(p, e, np.full(len(p), world.v_max), others,
                                         world.separation)
    # the candidates, their validity and the least cost, row by row (compiled.best_speed);
    # feasibility is judged by the same numeric check used everywhere else in the study
    arrays = world.obstacle_arrays
    return compiled.best_speed(
        *(np.ascontiguousarray(x, dtype=float) for x in (p, e, a, b)), float(world.v_max),
        float(world.lower), float(world.upper), arrays.kind, arrays.centre, arrays.scale,
        arrays.big, *(np.ascontiguousarray(x, dtype=float) for x in (sep_lo, sep_hi, others)),
        float(world.separation), BOUNDARY_BACKOFF)


# how much farther than the separation a step must stay, by the bound of ``_near_intervals``,
# for its interval to be skipped: far above the backoffs that move a boundary
FAR_SLACK = 1e-6


def _near_intervals(p: np.ndarray, e: np.ndarray, reach: np.ndarray, others: np.ndarray,
                    separation: float) -> tuple[np.ndarray, np.ndarray]:
    """The separation intervals (lo, hi) (B, M) of the steps p -> p + v e (p, e (B, 2)) against
    the steps of others (B, M, 2, 2) (``compiled._separation_interval``: the open interval of
    speeds v at which the two come closer than ``separation`` at some instant; NaN where no v
    does, (-inf, inf) where they start too close), computed only for the pairs that can come
    within ``separation`` at a speed up to ``reach`` (B,); NaN (no speed does) for the others.
    A pair can only when |p - q0| - reach |e| - |q1 - q0| <= separation (+ ``FAR_SLACK``):
    the two move apart at most that much in the step. Where a pair is skipped, every speed up
    to ``reach`` keeps it; its interval, if any, lies beyond
    ``reach`` by more than the boundary backoffs, which the callers treat as no interval."""
    return compiled.near_intervals(*(np.ascontiguousarray(v, dtype=float)
                                     for v in (p, e, reach, others)),
                                   float(separation), FAR_SLACK)


def group_response(xf: np.ndarray, xl: np.ndarray, xl_next: np.ndarray,
                   cost: FollowerCost | None = None, world: World | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The best responses of a group of k followers to the leader's step xl -> xl_next,
    resolved in index order: follower i's step keeps ``world.separation`` at every instant
    from her step, from the steps of followers 0..i-1 (as resolved) and from followers
    i+1..k-1 standing where they are.

    xf: (B, k, 4), xl, xl_next: (B, 4). Returns ``(u, feasible)``: (B, k, 2) with NaN rows
    where no speed keeps follower i valid and apart, and (B, k) bool. A follower with no valid
    control is ignored by those after him.
    """
    cost = FollowerCost() if cost is None else cost
    world = World() if world is None else world
    xf, xl, xl_next = (np.asarray(x, dtype=float) for x in (xf, xl, xl_next))
    if xf.ndim != 3 or xf.shape[2] != 4 or xl.shape != (len(xf), 4) or xl_next.shape != xl.shape:
        raise ValueError(f"group_response expects xf (B, k, 4), xl and xl_next (B, 4), got "
                         f"{xf.shape}, {xl.shape} and {xl_next.shape}")
    k = xf.shape[1]
    u = np.empty((len(xf), k, 2))
    feasible = np.empty((len(xf), k), dtype=bool)
    # every robot's step as resolved so far: [start, end], the followers standing until then
    steps = np.repeat(np.concatenate([xl[:, None, :2], xf[:, :, :2]], axis=1)[:, :, None],
                      2, axis=2)  # (B, 1 + k, 2, 2)
    steps[:, 0, 1] = xl_next[:, :2]
    for i in range(k):
        others = np.delete(steps, i + 1, axis=1)
        u[:, i], feasible[:, i] = best_response(xf[:, i], xl_next, cost, world, others)
        steps[:, i + 1, 1] = world.step(xf[:, i], u[:, i])[:, :2]
        steps[~feasible[:, i], i + 1] = np.nan
    return u, feasible


def _best_turn(xf: np.ndarray, xl_next: np.ndarray, cost: FollowerCost,
               world: World) -> np.ndarray:
    """Exact minimiser of f(w) = Q3 (alpha cos(w dt) + beta sin(w dt)) + R_w w^2 over
    [-w_max, w_max], alpha = dL' . d, beta = dL' . [-sin th, cos th] (``compiled.best_turn``:
    the breaks where f'' vanishes, then the root of f' in each piece where it changes
    sign). -> w (B,)."""
    return compiled.best_turn(np.ascontiguousarray(xf[:, 2:]),
                              np.ascontiguousarray(xl_next[:, 2:]), float(cost.q_align),
                              float(cost.r[1]), float(world.dt), -float(world.w_max),
                              float(world.w_max), 100)
