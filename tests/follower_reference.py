"""Frozen reference: ``best_response`` as of commit 5bf78a8, before the small-batch speed-up.

The data stage's output bytes depend on every bit of the follower's control, so the optimised
``stackguide.follower.best_response`` must agree with this copy exactly (``np.array_equal``, NaN
in the same places). It is deliberately a verbatim copy of the old arithmetic, including the
world geometry it used (``ray_free_intervals``, ``_ray_obstacle``, ``_ray_box``,
``is_valid_xy``), and only the ``World``'s data fields are read. Do not edit it to follow
changes in ``src``: it is the yardstick. ``varied_states`` draws the states both are compared
on. Used by tests/test_follower.py, tests/test_world.py and
benchmarks/bench_best_response_small.py.
"""

from __future__ import annotations

import numpy as np

from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import Obstacle, World, heading_state

BOUNDARY_BACKOFF = 1e-9


def reference_best_response(xf: np.ndarray, xl_next: np.ndarray, cost: FollowerCost | None = None,
                            world: World | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The old best response. xf, xl_next (B, 4) -> u (B, 2) (NaN where infeasible), ok (B,)."""
    cost = FollowerCost() if cost is None else cost
    world = World() if world is None else world
    xf = np.asarray(xf, dtype=float)
    xl_next = np.asarray(xl_next, dtype=float)
    if xf.ndim != 2 or xf.shape[1] != 4 or xl_next.shape != xf.shape:
        raise ValueError(f"best_response expects xf and xl_next of shape (B, 4), got "
                         f"{xf.shape} and {xl_next.shape}")
    v, feasible = _best_speed(xf, xl_next, cost, world)
    w = _best_turn(xf, xl_next, cost, world)
    u = np.stack([v, w], axis=-1)
    u[~feasible] = np.nan
    return u, feasible


def _best_speed(xf, xl_next, cost: FollowerCost, world: World):
    p, e = xf[:, :2], world.dt * xf[:, 2:]
    q1, q2 = np.asarray(cost.q_leader), np.asarray(cost.q_target)
    a = e**2 @ (q1 + q2) + cost.r[0]
    b = 2.0 * (e * (q1 * (p - xl_next[:, :2]) + q2 * (p - np.asarray(world.target)))).sum(-1)

    box_lo, box_hi, obs_lo, obs_hi = reference_ray_free_intervals(world, p, e)
    eps = BOUNDARY_BACKOFF
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(a > 0, -b / (2.0 * a), 0.0)
        cand = np.concatenate(
            [
                np.zeros((len(p), 1)),
                np.full((len(p), 1), world.v_max),
                vertex[:, None],
                (box_lo + eps * (1 + np.abs(box_lo)))[:, None],
                (box_hi - eps * (1 + np.abs(box_hi)))[:, None],
                obs_lo - eps * (1 + np.abs(obs_lo)),
                obs_hi + eps * (1 + np.abs(obs_hi)),
            ],
            axis=1,
        )
    cand = np.clip(np.nan_to_num(cand, nan=0.0, posinf=0.0, neginf=0.0), 0.0, world.v_max)
    valid = reference_is_valid_xy(world, p[:, :1] + cand * e[:, :1], p[:, 1:] + cand * e[:, 1:])
    j = np.where(valid, a[:, None] * cand**2 + b[:, None] * cand, np.inf)
    best = np.argmin(j, axis=1)
    rows = np.arange(len(p))
    return cand[rows, best], valid[rows, best]


def _best_turn(xf, xl_next, cost: FollowerCost, world: World) -> np.ndarray:
    d, dl = xf[:, 2:], xl_next[:, 2:]
    alpha = (dl * d).sum(-1)
    beta = dl[:, 1] * d[:, 0] - dl[:, 0] * d[:, 1]
    turn = _TurnCost(cost.q_align, cost.r[1], world.dt)
    breaks = turn.inflection_points(alpha, beta, -world.w_max, world.w_max)
    lo, hi = breaks[:, :-1], breaks[:, 1:]
    a_p = np.broadcast_to(alpha[:, None], lo.shape)
    b_p = np.broadcast_to(beta[:, None], lo.shape)
    roots = turn.stationary_points(lo, hi, a_p, b_p)
    cand = np.concatenate([breaks, roots], axis=1)
    vals = turn.f(cand, alpha[:, None], beta[:, None])
    vals = np.where(np.isnan(cand), np.inf, vals)
    return cand[np.arange(len(cand)), np.argmin(vals, axis=1)]


class _TurnCost:
    def __init__(self, q3: float, rw: float, dt: float):
        self.q3, self.rw, self.dt = q3, rw, dt

    def f(self, w, alpha, beta):
        phase = w * self.dt
        return self.q3 * (alpha * np.cos(phase) + beta * np.sin(phase)) + self.rw * w * w

    def df(self, w, alpha, beta):
        c, s = np.cos(w * self.dt), np.sin(w * self.dt)
        return self.q3 * self.dt * (beta * c - alpha * s) + 2.0 * self.rw * w

    def d2f(self, w, alpha, beta):
        c, s = np.cos(w * self.dt), np.sin(w * self.dt)
        return 2.0 * self.rw - self.q3 * self.dt**2 * (alpha * c + beta * s)

    def inflection_points(self, alpha, beta, w_lo: float, w_hi: float) -> np.ndarray:
        rho, psi = np.hypot(alpha, beta), np.arctan2(beta, alpha)
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = 2.0 * self.rw / (self.q3 * self.dt**2 * rho)
        has = np.isfinite(kappa) & (np.abs(kappa) <= 1.0)
        acos = np.arccos(np.clip(kappa, -1.0, 1.0))
        phi_lo, phi_hi = w_lo * self.dt, w_hi * self.dt
        per_branch = int(np.floor((phi_hi - phi_lo) / (2 * np.pi))) + 1
        zeros = []
        for branch in (psi + acos, psi - acos):
            first = np.ceil((phi_lo - branch) / (2 * np.pi))
            zeros.append(branch[:, None] + 2 * np.pi * (first[:, None] + np.arange(per_branch)))
        w = np.concatenate(zeros, axis=1) / self.dt
        w = np.where(has[:, None] & (w > w_lo) & (w < w_hi), w, w_hi)
        ends = np.ones((len(w), 1))
        return np.sort(np.concatenate([w_lo * ends, w, w_hi * ends], axis=1), axis=1)

    def stationary_points(self, lo, hi, alpha, beta, max_iter: int = 100) -> np.ndarray:
        out = np.full(lo.shape, np.nan)
        f_lo, f_hi = self.df(lo, alpha, beta), self.df(hi, alpha, beta)
        change = (np.sign(f_lo) != np.sign(f_hi)) & (hi > lo)
        if not change.any():
            return out
        a, b = alpha[change], beta[change]
        neg = np.where(f_lo[change] < 0, lo[change], hi[change])
        pos = np.where(f_lo[change] < 0, hi[change], lo[change])
        x = 0.5 * (neg + pos)
        active = np.arange(len(x))
        for _ in range(max_iter):
            xa, na, pa, aa, ba = x[active], neg[active], pos[active], a[active], b[active]
            fx = self.df(xa, aa, ba)
            na = np.where(fx < 0, xa, na)
            pa = np.where(fx > 0, xa, pa)
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = xa - fx / self.d2f(xa, aa, ba)
            inside = (newton > np.minimum(na, pa)) & (newton < np.maximum(na, pa))
            x_new = np.where(fx == 0, xa, np.where(inside, newton, 0.5 * (na + pa)))
            moving = np.abs(x_new - xa) > 1e-15 * (1.0 + np.abs(xa))
            x[active], neg[active], pos[active] = x_new, na, pa
            active = active[moving]
            if not len(active):
                break
        out[change] = x
        return out


# ---------------------------------------------------------------------- world geometry (old)
_FACES = {
    "linf": np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]),
    "l1": np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]),
}


def reference_is_valid_xy(world: World, px, py):
    ok = (np.asarray(px) >= world.lower) & (px <= world.upper) & (py >= world.lower) & (
        py <= world.upper)
    for ob in world.obstacles:
        ok &= reference_clearance(px, py, ob, world.margin) >= 0.0
    return ok


def reference_clearance(px, py, ob: Obstacle, margin: float):
    z1 = np.abs(px - ob.centre[0]) / ob.scale[0]
    z2 = np.abs(py - ob.centre[1]) / ob.scale[1]
    if ob.norm == "l1":
        n = z1 + z2
    elif ob.norm == "l2":
        n = np.sqrt(z1 * z1 + z2 * z2)
    else:
        n = np.maximum(z1, z2)
    return n - (ob.radius + margin)


def reference_ray_free_intervals(world: World, p, d):
    box_lo, box_hi = _ray_box(p, d, world.lower, world.upper)
    lo = np.empty((len(p), len(world.obstacles)))
    hi = np.empty_like(lo)
    for j, ob in enumerate(world.obstacles):
        lo[:, j], hi[:, j] = _ray_obstacle(p, d, ob, world.margin)
    return box_lo, box_hi, lo, hi


def _ray_obstacle(p, d, ob: Obstacle, margin: float):
    z0, e = (p - np.asarray(ob.centre)) / np.asarray(ob.scale), d / np.asarray(ob.scale)
    big = ob.radius + margin
    if ob.norm == "l2":
        a = np.einsum("bi,bi->b", e, e)
        b = np.einsum("bi,bi->b", z0, e)
        c = np.einsum("bi,bi->b", z0, z0) - big**2
        disc = b * b - a * c
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            lo, hi = (-b - root) / a, (-b + root) / a
        empty = (disc <= 0.0) | (a == 0.0)
        return np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)
    faces = _FACES[ob.norm]
    az0, ae = z0 @ faces.T, e @ faces.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cross = (big - az0) / ae
    lo = np.where(ae < 0, t_cross, -np.inf).max(axis=-1)
    hi = np.where(ae > 0, t_cross, np.inf).min(axis=-1)
    never = np.any((ae == 0) & (az0 >= big), axis=-1)
    return np.where(never, np.inf, lo), np.where(never, -np.inf, hi)


def _ray_box(p, d, lower: float, upper: float):
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lower - p) / d, (upper - p) / d
    inside = (p >= lower) & (p <= upper)
    lo_ax = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi_ax = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo_ax.max(axis=-1), hi_ax.min(axis=-1)


# ---------------------------------------------------------------------- the comparison set
def other_worlds() -> tuple[World, ...]:
    """Worlds besides the paper's: scaled obstacles of every norm (two circles, so norms
    repeat), and no obstacles at all."""
    scaled = (
        Obstacle((3.0, 3.0), 1.0, "l2", (2.0, 0.5)),
        Obstacle((7.0, 7.0), 0.8, "l1", (1.5, 1.0)),
        Obstacle((5.0, 2.0), 0.5, "linf"),
        Obstacle((7.5, 3.5), 0.6, "l2"),
    )
    return World(scaled, margin=0.05), World(obstacles=())


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """True when a and b have one shape and dtype and every element has the same bits
    (stricter than ``np.array_equal``: tells -0.0 from 0.0, needs NaN in the same places).
    A NaN's sign and payload are not compared: IEEE 754 leaves which operand's NaN an
    operation returns to the hardware and the compiler (numpy's loops and the compiled
    kernels of ``sim.compiled`` order the operands of a sum differently), and no comparison
    or output of ours reads them."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype == np.float64:
        nan = np.isnan(a)
        if not np.array_equal(nan, np.isnan(b)):
            return False
        a, b = np.where(nan, 0.0, a).view(np.uint64), np.where(nan, 0.0, b).view(np.uint64)
    return bool(np.array_equal(a, b))


def random_cost(rng: np.random.Generator) -> FollowerCost:
    """Cost weights drawn like tests/test_follower.py's hypothesis strategy, exact zeros and
    non-convex turn costs (|Q3| large against R_w) included."""
    w = rng.uniform([0, 0, 0, 0, -60, 0, 0], [30, 30, 2, 2, 60, 5, 3])
    w[rng.random(7) < 0.15] = 0.0
    return FollowerCost((w[0], w[1]), (w[2], w[3]), w[4], (w[5], w[6]))


def varied_states(world: World, n: int, rng: np.random.Generator):
    """About n follower states (B, 4) and leader next states (B, 4) of every kind the solver
    branches on: uniform valid positions with all headings and the leader near (within 1.5)
    or far (anywhere, outside the box too); positions on the inflated obstacle boundaries and
    exactly on the box edges and corners, some just outside (invalid starts); headings along
    the axes and diagonals (rays parallel to faces); the leader on the follower, on the
    target, or heading along or against him (turn optimum exactly at 0 or at an end)."""
    k = max(n // (3 + len(world.obstacles)), 1)  # states per kind
    lo, hi = world.lower, world.upper

    def valid_uniform(m):
        out = np.empty((0, 2))
        while len(out) < m:
            q = rng.uniform(lo, hi, (2 * m + 8, 2))
            out = np.concatenate([out, q[reference_is_valid_xy(world, q[:, 0], q[:, 1])]])
        return out[:m]

    def headings(m):
        th = rng.uniform(-np.pi, np.pi, m)
        d = np.stack([np.cos(th), np.sin(th)], axis=-1)
        axis = rng.random(m) < 0.25  # exactly along an axis or a diagonal
        exact = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]
                         + [[sx * np.sqrt(0.5), sy * np.sqrt(0.5)]
                            for sx in (1, -1) for sy in (1, -1)])
        d[axis] = exact[rng.integers(0, len(exact), axis.sum())]
        return d

    pos = [valid_uniform(k), valid_uniform(k)]
    for ob in world.obstacles:  # on the inflated boundary, rounding either side
        big = ob.radius + world.margin
        t = rng.uniform(-1, 1, k)
        if ob.norm == "l2":
            u = np.stack([np.cos(np.pi * t), np.sin(np.pi * t)], axis=-1)
        elif ob.norm == "l1":
            s = np.sign(rng.uniform(-1, 1, (k, 2)))
            u = np.stack([t, 1 - np.abs(t)], axis=-1) * s
        else:
            side = rng.integers(0, 2, k)
            u = np.where(side[:, None] == 0, np.stack([np.ones(k), t], -1),
                         np.stack([t, np.ones(k)], -1)) * np.sign(rng.uniform(-1, 1, (k, 1)))
        u[rng.random(k) < 0.2] = [1.0, 0.0]  # face midpoints and vertices exactly
        pos.append(np.asarray(ob.centre) + big * u * np.asarray(ob.scale))
    edge = rng.uniform(lo, hi, (k, 2))  # on the box edges and corners, a few just outside
    side = rng.integers(0, 4, k)
    edge[side == 0, 0], edge[side == 1, 0] = lo, hi
    edge[side == 2, 1], edge[side == 3, 1] = lo, hi
    edge[rng.random(k) < 0.2] = [lo, hi]
    edge[rng.random(k) < 0.1] += rng.choice([-1e-12, 1e-12], (1, 2))
    pos.append(edge)
    p = np.concatenate(pos)
    d = headings(len(p))
    xf = np.concatenate([p, d], axis=1)

    m = len(p)
    kind = rng.integers(0, 6, m)
    pl = np.where((kind == 0)[:, None], rng.uniform(-2, 12, (m, 2)),
                  p + rng.uniform(-1.5, 1.5, (m, 2)))
    pl[kind == 1] = p[kind == 1]
    pl[kind == 2] = world.target
    dl = headings(m)
    dl[kind == 3] = d[kind == 3]  # along him: the turn optimum is w = 0 exactly
    dl[kind == 4] = -d[kind == 4]  # against him
    xl = np.concatenate([pl, dl], axis=1)
    xf[:2, 0] = np.nan  # non-finite input gives a NaN row
    return xf, xl


def reference_states(world: World, n: int, rng: np.random.Generator):
    """n valid follower states (n, 4) with their leaders near by, as the planners see them."""
    p = np.empty((0, 2))
    while len(p) < n:
        q = rng.uniform(world.lower, world.upper, (2 * n, 2))
        p = np.concatenate([p, q[reference_is_valid_xy(world, q[:, 0], q[:, 1])]])
    p = p[:n]
    xf = heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, n))
    pl = p + rng.uniform(-1.5, 1.5, p.shape)
    return xf, heading_state(pl[:, 0], pl[:, 1], rng.uniform(-np.pi, np.pi, n))
