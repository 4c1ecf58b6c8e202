"""The world's geometry compiled (numba): the ray, segment and moving-point queries that the
lead planners and the follower's best response make thousands of times per plan.

Each kernel loops over a batch of B small problems (rays, segments, pairs of moving points)
in one call, where the numpy formulation spent nearly all its time in the per-call overhead of
a few dozen array operations on B ~ 20-240 rows. The arithmetic is the numpy formulation's,
operation for operation (the same roundings, no fast-math, no contraction into FMA), so the
results are bitwise those of the batched numpy code they replace (checked on random batches,
``tests/test_compiled.py``) and independent of the CPU they run on.

Obstacles enter as ``ObstacleArrays``: a kind code per obstacle (``L2``, ``L1``, ``LINF``),
centres and scales (M, 2), radii (M,) and ``big`` = radius + margin (M,). Kernels compile on
first use and are cached on disk (numba's ``cache=True``, beside this module or in
``NUMBA_CACHE_DIR``), so a process loads them instead of compiling again.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stackguide.sim.world import Obstacle

Array = np.ndarray  # the kernels' float64 (and int64) arrays
L2, L1, LINF = 0, 1, 2
KINDS = {"l2": L2, "l1": L1, "linf": LINF}
# outward normals (x, y) of the four faces of the l1 and l_inf unit balls, scaled coordinates
_L1_FACES = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
_LINF_FACES = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))
_EPS = 1e-12
# numpy's arithmetic: a division by zero gives inf or nan, not ZeroDivisionError
_kernel = numba.njit(cache=True, error_model="numpy")


@_kernel
def _min(a: float, b: float) -> float:
    """np.minimum of two floats, bit for bit: NaN from either, and b on a tie (so -0.0 and 0.0
    come out as numpy's do; a reduction is _min(_min(v0, v1), v2) ...)."""
    return a if (a < b or np.isnan(a)) else b


@_kernel
def _max(a: float, b: float) -> float:
    """np.maximum of two floats, bit for bit (as ``_min``)."""
    return a if (a > b or np.isnan(a)) else b


class ObstacleArrays(NamedTuple):
    """A world's obstacles as arrays: kind (M,) int, centre (M, 2), scale (M, 2), radius (M,),
    big (M,) = radius + margin."""

    kind: np.ndarray
    centre: np.ndarray
    scale: np.ndarray
    radius: np.ndarray
    big: np.ndarray

    @classmethod
    def of(cls, obstacles: Sequence[Obstacle], margin: float) -> ObstacleArrays:
        """From ``World.obstacles`` and its margin."""
        return cls(np.array([KINDS[o.norm] for o in obstacles], dtype=np.int64),
                   np.array([o.centre for o in obstacles], dtype=float).reshape(-1, 2),
                   np.array([o.scale for o in obstacles], dtype=float).reshape(-1, 2),
                   np.array([o.radius for o in obstacles], dtype=float),
                   np.array([o.radius + margin for o in obstacles], dtype=float))


@_kernel
def _scaled_norm(px: float, py: float, kind: int, cx: float, cy: float, sx: float,
                 sy: float) -> float:
    """||diag(1/s)(p - c)|| of one point in the obstacle's norm; the division is skipped for a
    unit scale, as ``world.scaled_norm`` skips it."""
    zx, zy = px - cx, py - cy
    if sx != 1.0:
        zx = zx / sx
    if sy != 1.0:
        zy = zy / sy
    if kind == L2:
        return np.sqrt(zx * zx + zy * zy)
    zx, zy = abs(zx), abs(zy)
    return zx + zy if kind == L1 else _max(zx, zy)


@_kernel
def _is_valid(px: float, py: float, lower: float, upper: float, kind: Array, centre: Array,
              scale: Array, big: Array) -> bool:
    """``World.is_valid`` of one point."""
    if not (px >= lower and px <= upper and py >= lower and py <= upper):
        return False
    for j in range(kind.shape[0]):
        if not (_scaled_norm(px, py, kind[j], centre[j, 0], centre[j, 1], scale[j, 0],
                             scale[j, 1]) >= big[j]):
            return False
    return True


@_kernel
def _box_interval(pa: float, da: float, lower: float, upper: float) -> tuple[float, float]:
    """The closed interval (lo, hi) of t where pa + t da lies in [lower, upper] (one axis)."""
    if da == 0.0:
        inside = pa >= lower and pa <= upper
        return (-np.inf, np.inf) if inside else (np.inf, -np.inf)
    t1, t2 = (lower - pa) / da, (upper - pa) / da
    return _min(t1, t2), _max(t1, t2)


@_kernel
def _obstacle_interval(px: float, py: float, dx: float, dy: float, kind: int, cx: float,
                       cy: float, sx: float, sy: float, big: float) -> tuple[float, float]:
    """The open interval (lo, hi) of t where p + t d is strictly inside one obstacle with its
    margin; (inf, -inf) when never. l2: the roots of a quadratic; l1 and l_inf: four
    half-planes."""
    zx, zy = (px - cx) / sx, (py - cy) / sy
    ex, ey = dx / sx, dy / sy
    if kind == L2:
        a = ex * ex + ey * ey
        b = zx * ex + zy * ey
        c = (zx * zx + zy * zy) - big * big
        disc = b * b - a * c
        if disc <= 0.0 or a == 0.0:
            return np.inf, -np.inf
        root = np.sqrt(_max(disc, 0.0))
        return (-b - root) / a, (-b + root) / a
    faces = _L1_FACES if kind == L1 else _LINF_FACES
    lo, hi = -np.inf, np.inf
    for f in range(4):
        fx, fy = faces[f]
        az0, ae = fx * zx + fy * zy, fx * ex + fy * ey  # a . z(t) = az0 + t ae < big
        if ae == 0.0:
            if az0 >= big:  # parallel to a face, outside it
                return np.inf, -np.inf
            continue
        t_cross = (big - az0) / ae
        if ae < 0.0:
            lo = _max(lo, t_cross)
        else:
            hi = _min(hi, t_cross)
    return lo, hi


@_kernel
def ray_ends(p: Array, d: Array, lower: float, upper: float, kind: Array, centre: Array,
             scale: Array, big: Array, out: Array) -> None:
    """``World.ray_ends``: write to out (2 + 2M, B) the rows box_lo, box_hi, obs_lo (M rows),
    obs_hi (M rows) of the rays p + t d, p and d (B, 2)."""
    m = kind.shape[0]
    for i in range(p.shape[0]):
        px, py, dx, dy = p[i, 0], p[i, 1], d[i, 0], d[i, 1]
        lo_x, hi_x = _box_interval(px, dx, lower, upper)
        lo_y, hi_y = _box_interval(py, dy, lower, upper)
        out[0, i], out[1, i] = _max(lo_x, lo_y), _min(hi_x, hi_y)
        for j in range(m):
            out[2 + j, i], out[2 + m + j, i] = _obstacle_interval(
                px, py, dx, dy, kind[j], centre[j, 0], centre[j, 1], scale[j, 0], scale[j, 1],
                big[j])


@_kernel
def max_free_step(p: Array, d: Array, t_max: float, lower: float, upper: float, kind: Array,
                  centre: Array, scale: Array, big: Array) -> Array:
    """``World.max_free_step``: the largest t in [0, t_max] with p + s d valid for every s in
    [0, t], backed off by a relative 1e-9 from the first boundary and halved while the end
    point fails ``is_valid``. p, d (B, 2) -> (B,)."""
    n, m = p.shape[0], kind.shape[0]
    out = np.empty(n)
    for i in range(n):
        px, py, dx, dy = p[i, 0], p[i, 1], d[i, 0], d[i, 1]
        t = _min(t_max, _min(_box_interval(px, dx, lower, upper)[1],
                             _box_interval(py, dy, lower, upper)[1]))
        entry = np.inf  # the first obstacle entered ahead of the start: the run ends there
        for j in range(m):
            lo, hi = _obstacle_interval(px, py, dx, dy, kind[j], centre[j, 0], centre[j, 1],
                                        scale[j, 0], scale[j, 1], big[j])
            entry = _min(entry, lo if (lo < hi and lo >= 0.0) else np.inf)
        t = _min(t, entry)
        t = _max(t * (1.0 - 1e-9) - 1e-12, 0.0)
        for _ in range(64):  # 2^-64 of any step is below the position's resolution
            if _is_valid(px + t * dx, py + t * dy, lower, upper, kind, centre, scale, big):
                break
            t *= 0.5
        else:
            t = 0.0
        out[i] = t
    return out


@_kernel
def _clip01(t: float) -> float:
    return _min(_max(t, 0.0), 1.0)


@_kernel
def _swept_one(p0x: float, p0y: float, p1x: float, p1y: float, kind: int, cx: float,
               cy: float, sx: float, sy: float, radius: float) -> float:
    """The least body clearance (margin 0) to one obstacle along the segment p0 -> p1. l2: at
    the centre's projection; l1 and l_inf: at an end or a kink of the piecewise-linear
    norm."""
    ax, ay = (p0x - cx) / sx, (p0y - cy) / sy
    bx, by = (p1x - p0x) / sx, (p1y - p0y) / sy
    if kind == L2:
        bb = bx * bx + by * by
        t = _clip01(-(ax * bx + ay * by) / (bb if bb > 0 else 1.0))
        return np.hypot(ax + t * bx, ay + t * by) - radius
    norm = np.inf
    for k in range(6):
        if k < 2:
            t = float(k)
        else:
            num, den = ((-ax, bx), (-ay, by), (ay - ax, bx - by), (-(ax + ay), bx + by))[k - 2]
            t = _clip01(num / den if den != 0 else 0.0)
        qx, qy = abs(ax + t * bx), abs(ay + t * by)
        norm = _min(norm, qx + qy if kind == L1 else _max(qx, qy))
    return norm - radius


@_kernel
def swept_clearance(p0: Array, p1: Array, kind: Array, centre: Array, scale: Array,
                    radius: Array) -> Array:
    """``World.swept_clearance``: ``_swept_one`` of each segment p0 -> p1 (B, 2) each and
    each obstacle: (B, M)."""
    n, m = p0.shape[0], kind.shape[0]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            out[i, j] = _swept_one(p0[i, 0], p0[i, 1], p1[i, 0], p1[i, 1], kind[j],
                                   centre[j, 0], centre[j, 1], scale[j, 0], scale[j, 1],
                                   radius[j])
    return out


@_kernel
def _moving_one(a0x: float, a0y: float, a1x: float, a1y: float, b0x: float, b0y: float,
                b1x: float, b1y: float) -> float:
    """The least distance over one step of two points moving linearly in time, a0 -> a1 and
    b0 -> b1: their difference is affine in time, nearest the origin at its projection."""
    r0x, r0y = a0x - b0x, a0y - b0y
    drx, dry = (a1x - b1x) - r0x, (a1y - b1y) - r0y
    dd = drx * drx + dry * dry
    t = _clip01(-(r0x * drx + r0y * dry) / (dd if dd > 0 else 1.0))
    return np.hypot(r0x + t * drx, r0y + t * dry)


@_kernel
def min_distance_moving(a0: Array, a1: Array, b0: Array, b1: Array) -> Array:
    """``world.min_distance_moving`` on (B, 2) arrays: ``_moving_one`` of each row: (B,)."""
    out = np.empty(a0.shape[0])
    for i in range(a0.shape[0]):
        out[i] = _moving_one(a0[i, 0], a0[i, 1], a1[i, 0], a1[i, 1], b0[i, 0], b0[i, 1],
                             b1[i, 0], b1[i, 1])
    return out


@_kernel
def clearance_normal(p: Array, probes: Array, lower: float, upper: float, kind: Array,
                     centre: Array, scale: Array, big: Array) -> tuple[Array, Array, Array]:
    """The exact clearance (B,) of positions p (B, 2) to the obstacles (margin included) and
    the box walls, and the unit normal (nx, ny) of its central difference over ``probes``
    (5, 2) = [0, +x, -x, +y, -y] offsets: the normal the lead policies slide by (``steer``).
    Near a face it is the face's normal; at a vertex of a convex obstacle it averages the
    faces', a supporting direction, so sliding along its tangent never aims into the obstacle
    (an interpolated grid gradient mixes faces near a vertex, and a slide along its tangent
    stalled her against the face)."""
    n, m = p.shape[0], kind.shape[0]
    c, nx, ny = np.empty(n), np.empty(n), np.empty(n)
    at = np.empty(5)
    for i in range(n):
        for k in range(5):
            qx, qy = p[i, 0] + probes[k, 0], p[i, 1] + probes[k, 1]
            clear = np.inf
            for j in range(m):
                norm = _scaled_norm(qx, qy, kind[j], centre[j, 0], centre[j, 1], scale[j, 0],
                                    scale[j, 1])
                clear = _min(clear, norm - big[j])
            walls = _min(_min(qx - lower, upper - qx), _min(qy - lower, upper - qy))
            at[k] = _min(clear, walls)
        gx, gy = at[1] - at[2], at[3] - at[4]
        norm = _max(np.hypot(gx, gy), _EPS)
        c[i], nx[i], ny[i] = at[0], gx / norm, gy / norm
    return c, nx, ny


@_kernel
def _separation_interval(px: float, py: float, ex: float, ey: float, q0x: float, q0y: float,
                         q1x: float, q1y: float, separation: float) -> tuple[float, float]:
    """The open interval (lo, hi) of speeds v at which the step p -> p + v e comes closer than
    ``separation`` to the step q0 -> q1 at some instant, both moving linearly in time;
    (nan, nan) where no v does (or the other is NaN), (-inf, inf) where they start too close.

    Their difference runs from a = p - q0 to b(v) = c + v e, c = a - (q1 - q0), in a straight
    line, so the step is too close when b(v) lies in the shadow of the open disc of radius
    ``separation`` seen from a: the disc's near arc and the two tangent half-lines beyond the
    tangent points bound it, a convex set, unbounded beyond the disc. The ends are where the
    line b(v) crosses them, or infinite where the line runs on inside the cone."""
    ax, ay = px - q0x, py - q0y
    cx, cy = ax - (q1x - q0x), ay - (q1y - q0y)
    s2 = separation**2
    aa = ax * ax + ay * ay
    ee, ce, cc = ex * ex + ey * ey, cx * ex + cy * ey, cx * cx + cy * cy
    first, last, count = np.inf, -np.inf, 0
    root = np.sqrt(ce * ce - ee * (cc - s2))  # the line's crossings of the circle
    for k in range(4):
        if k < 2:
            v = (-ce - root) / ee if k == 0 else (-ce + root) / ee
            xx, xy = cx + v * ex, cy + v * ey
            if not (xx * ax + xy * ay >= s2 * (1 - 1e-12)):  # on the arc facing a
                continue
        else:  # the tangent points T and the half-lines T + l (T - a)
            sign = 1.0 if k == 2 else -1.0
            side = np.sqrt(_max(aa - s2, 0.0)) * separation / aa
            tx = (s2 / aa) * ax + sign * side * -ay
            ty = (s2 / aa) * ay + sign * side * ax
            gx, gy, rx, ry = tx - ax, ty - ay, tx - cx, ty - cy
            det = gx * ey - ex * gy
            v = (gx * ry - gy * rx) / det
            if not ((ex * ry - ey * rx) / det >= 0.0 and det != 0):
                continue
        if np.isfinite(v):
            first, last, count = _min(first, v), _max(last, v), count + 1
    if aa < s2:
        return -np.inf, np.inf
    # the shadow is unbounded (the cone beyond the disc): an end of the line far along +-e
    # stays in it when that direction is within the cone's half-angle of -a
    towards = -(ax * ex + ay * ey) / np.sqrt(aa * ee)  # cos of the angle between e and -a
    half = np.sqrt(_max(1.0 - s2 / aa, 0.0))  # cos of the cone's half-angle
    plus, minus = towards > half, -towards > half
    if not (count >= 2 or ((plus or minus) and count >= 1)):  # the line misses the shadow
        return np.nan, np.nan
    return (-np.inf if minus else first), (np.inf if plus else last)


@_kernel
def _near_interval(px: float, py: float, ex: float, ey: float, reach: float, q0x: float,
                   q0y: float, q1x: float, q1y: float, separation: float,
                   far_slack: float) -> tuple[float, float]:
    """``_separation_interval`` of the step p -> p + v e against q0 -> q1, computed only where
    the two can come within ``separation`` (+ ``far_slack``) at a speed up to ``reach``:
    |p - q0| - reach |e| - |q1 - q0| bounds how close they come; (nan, nan) beyond it (NaN
    others stay near: computed)."""
    bound = np.hypot(px - q0x, py - q0y) - reach * np.hypot(ex, ey) - np.hypot(q1x - q0x,
                                                                                q1y - q0y)
    if bound > separation + far_slack:
        return np.nan, np.nan
    return _separation_interval(px, py, ex, ey, q0x, q0y, q1x, q1y, separation)


@_kernel
def near_intervals(p: Array, e: Array, reach: Array, others: Array, separation: float,
                   far_slack: float) -> tuple[Array, Array]:
    """``sim.follower._near_intervals``: ``_near_interval`` of the steps p -> p + v e (p, e
    (B, 2)) with reach (B,) against each step of others (B, M, 2, 2): (lo, hi) (B, M)."""
    n, m = others.shape[0], others.shape[1]
    lo, hi = np.empty((n, m)), np.empty((n, m))
    for i in range(n):
        for j in range(m):
            lo[i, j], hi[i, j] = _near_interval(
                p[i, 0], p[i, 1], e[i, 0], e[i, 1], reach[i], others[i, j, 0, 0],
                others[i, j, 0, 1], others[i, j, 1, 0], others[i, j, 1, 1], separation,
                far_slack)
    return lo, hi


@_kernel
def steer(xl: Array, q: Array, hx: Array, hy: Array, gains: Array, probes: Array,
          lower: float, upper: float, kind: Array, centre: Array, scale: Array,
          big: Array) -> Array:
    """``LeadPolicies.steer``: her controls u (B, 2) at states xl (B, 4) toward lead points
    q (B, 2) with unit heading targets (hx, hy) (B,) each, before the cap of v dt. ``gains``
    (8,) = [1 / blend, heading_bias, slide_clearance, slide_push, 1 / dt, w_max, v_max,
    speed_gain]; the clearance normal is ``clearance_normal``'s over ``probes``."""
    inv_blend, bias, slide_clearance, push, inv_dt, w_max, v_max, gain = (
        gains[0], gains[1], gains[2], gains[3], gains[4], gains[5], gains[6], gains[7])
    n = xl.shape[0]
    u = np.empty((n, 2))
    clear, nx, ny = clearance_normal(xl[:, :2].copy(), probes, lower, upper, kind, centre,
                                     scale, big)
    for i in range(n):
        dx, dy = q[i, 0] - xl[i, 0], q[i, 1] - xl[i, 1]
        dist = np.hypot(dx, dy)
        s = _min(dist * inv_blend, 1.0)
        toward = s / _max(dist, _EPS)
        along = 1.0 - s + bias * s
        ax, ay = toward * dx + along * hx[i], toward * dy + along * hy[i]
        inward = ax * nx[i] + ay * ny[i]
        corr = push - inward if (clear[i] < slide_clearance and inward < 0.0) else 0.0
        ax, ay = ax + corr * nx[i], ay + corr * ny[i]
        err = np.arctan2(ay, ax) - np.arctan2(xl[i, 3], xl[i, 2])
        err = (err + np.pi) % (2.0 * np.pi) - np.pi
        align = _max(np.cos(err), 0.0)
        u[i, 0] = _min(gain * dist, v_max) * align * align
        u[i, 1] = _min(_max(err * inv_dt, -w_max), w_max)
    return u


@_kernel
def unicycle_step(x: Array, u: Array, dt: float) -> Array:
    """``world.unicycle`` on rows: x (B, 4) = [px, py, cos th, sin th], u (B, 2) = [v, w] ->
    x' (B, 4); the position moves along the old heading, the heading turns by w dt exactly."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        px, py, c0, s0, v, w = x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i, 0], u[i, 1]
        c, s = np.cos(w * dt), np.sin(w * dt)
        out[i, 0], out[i, 1] = px + dt * v * c0, py + dt * v * s0
        out[i, 2], out[i, 3] = c * c0 - s * s0, s * c0 + c * s0
    return out


@_kernel
def grid_lookup(p: Array, coef: Array, n: int, inv_spacing: float, origin: float) -> Array:
    """``control.lead.GridLookup``: bilinear interpolation of K channels at positions
    p (B, 2) from the patch coefficients coef ((n - 1)^2, 4, K), positions clamped to the
    grid: (B, K)."""
    m, k = p.shape[0], coef.shape[2]
    out = np.empty((m, k))
    top = n - 1 - 1e-9
    for i in range(m):
        gx = _min(_max((p[i, 0] - origin) * inv_spacing, 0.0), top)
        gy = _min(_max((p[i, 1] - origin) * inv_spacing, 0.0), top)
        ix, iy = int(gx), int(gy)
        fx, fy = gx - ix, gy - iy
        cell = ix * (n - 1) + iy
        for j in range(k):
            out[i, j] = (coef[cell, 0, j] + fx * coef[cell, 1, j]
                         + fy * (coef[cell, 2, j] + fx * coef[cell, 3, j]))
    return out


@_kernel
def nearest_node_lead(p: Array, steps: Array, walk: Array, delta: Array, n: int,
                      inv_spacing: float, origin: float) -> tuple[Array, Array]:
    """``control.lead.LeadField.lead``: at the grid node nearest each position p (B, 2), the
    point ``steps`` (B,) walk steps down the field (walk (S + 1, n^2, 2)) and the descent
    direction (delta (n^2, 2)): (B, 2) each."""
    m = p.shape[0]
    q, d = np.empty((m, 2)), np.empty((m, 2))
    for i in range(m):
        ix = int(_min(_max(np.rint((p[i, 0] - origin) * inv_spacing), 0.0), n - 1.0))
        iy = int(_min(_max(np.rint((p[i, 1] - origin) * inv_spacing), 0.0), n - 1.0))
        node = ix * n + iy
        q[i, 0], q[i, 1] = walk[steps[i], node, 0], walk[steps[i], node, 1]
        d[i, 0], d[i, 1] = delta[node, 0], delta[node, 1]
    return q, d


@_kernel
def _newton_root(lo: float, hi: float, rising: bool, a: float, b: float, dt: float,
                 q3dt: float, q3dt2: float, rw2: float, max_iter: int) -> float:
    """The root of f'(w) = q3dt (b cos(w dt) - a sin(w dt)) + rw2 w in the bracket [lo, hi],
    where f' is monotone and changes sign (``rising``: f'(lo) < 0): safeguarded Newton (a
    Newton step when it stays strictly inside the bracket, else bisection) until the step is
    below 1e-15 (1 + |w|), at most ``max_iter`` steps; q3dt2 = q3 dt^2."""
    neg, pos = (lo, hi) if rising else (hi, lo)  # f'(neg) <= 0 <= f'(pos)
    x = 0.5 * (neg + pos)
    root = x
    for _ in range(max_iter):
        phase = x * dt
        c, s = np.cos(phase), np.sin(phase)
        fx = q3dt * (b * c - a * s) + rw2 * x  # f'(x)
        if fx < 0:
            neg = x
        if fx > 0:
            pos = x
        newton = x - fx / (rw2 - q3dt2 * (a * c + b * s))  # fx / f''(x); +-inf: outside
        if fx == 0:
            x_new = x
        elif _min(neg, pos) < newton < _max(neg, pos):
            x_new = newton
        else:
            x_new = 0.5 * (neg + pos)
        root = x_new
        if not abs(x_new - x) > 1e-15 * (1.0 + abs(x)):
            break
        x = x_new
    return root


@_kernel
def _turn_f_df(w: float, alpha: float, beta: float, q3: float, rw: float,
               dt: float) -> tuple[float, float]:
    """f(w) = q3 (alpha cos(w dt) + beta sin(w dt)) + rw w^2 and f'(w)."""
    phase = w * dt
    c, s = np.cos(phase), np.sin(phase)
    return (q3 * (alpha * c + beta * s) + rw * w * w,
            q3 * dt * (beta * c - alpha * s) + 2.0 * rw * w)


@_kernel
def best_turn(d: Array, dl: Array, q3: float, rw: float, dt: float, w_lo: float,
              w_hi: float, max_iter: int) -> Array:
    """``sim.follower._best_turn``: the exact minimiser over [w_lo, w_hi] of f(w) = q3 (alpha
    cos(w dt) + beta sin(w dt)) + rw w^2, alpha = dl . d, beta = dl . [-d_y, d_x], for his
    headings d and the leader's next headings dl (B, 2) each: (B,).

    f'' = 2 rw - q3 dt^2 rho cos(w dt - psi) vanishes where w dt = psi +- arccos(kappa) + 2 pi k
    (kappa = 2 rw / (q3 dt^2 rho)); f' is monotone between those breaks, so the minimum is at
    a break or at the one root of f' in a piece where f' changes sign (``_newton_root``).
    Ties go to the first candidate (breaks in ascending order, then the roots), as
    ``np.argmin`` breaks them."""
    n = d.shape[0]
    two_pi = 2 * np.pi
    phi_lo, phi_hi = w_lo * dt, w_hi * dt
    per_branch = int(np.floor((phi_hi - phi_lo) / two_pi)) + 1  # zeros of f'' per branch
    p = 2 * per_branch + 2
    breaks, f_breaks, df_breaks = np.empty(p), np.empty(p), np.empty(p)
    out = np.empty(n)
    for i in range(n):
        alpha = (0.0 + dl[i, 0] * d[i, 0]) + dl[i, 1] * d[i, 1]  # numpy's sum: 0 + a + b
        beta = dl[i, 1] * d[i, 0] - dl[i, 0] * d[i, 1]
        rho = np.hypot(alpha, beta)
        kappa = 2.0 * rw / (q3 * dt**2 * rho)
        has = np.isfinite(kappa) and abs(kappa) <= 1.0
        breaks[0], breaks[p - 1] = w_lo, w_hi
        psi = np.arctan2(beta, alpha)
        acos = np.arccos(_min(_max(kappa, -1.0), 1.0))
        for side in range(2):
            branch = psi + acos if side == 0 else psi - acos
            first = np.ceil((phi_lo - branch) / two_pi)  # the first turn k at or above phi_lo
            for k in range(per_branch):
                w = (branch + two_pi * (first + k)) / dt
                breaks[1 + side * per_branch + k] = (w if (has and w > w_lo and w < w_hi)
                                                     else w_hi)
        for a in range(1, p):  # insertion sort: ascending, as np.sort
            v, b = breaks[a], a - 1
            while b >= 0 and breaks[b] > v:
                breaks[b + 1] = breaks[b]
                b -= 1
            breaks[b + 1] = v
        for a in range(p):
            f_breaks[a], df_breaks[a] = _turn_f_df(breaks[a], alpha, beta, q3, rw, dt)
        best, f_best = breaks[0], f_breaks[0]
        for a in range(1, p):
            if f_breaks[a] < f_best or (np.isnan(f_breaks[a]) and not np.isnan(f_best)):
                best, f_best = breaks[a], f_breaks[a]
        for a in range(p - 1):  # one stationary point inside each piece where f' changes sign
            lo, hi = breaks[a], breaks[a + 1]
            if not (np.sign(df_breaks[a]) != np.sign(df_breaks[a + 1]) and hi > lo):
                continue
            x = _newton_root(lo, hi, df_breaks[a] < 0, alpha, beta, dt, q3 * dt, q3 * dt**2,
                             2.0 * rw, max_iter)
            fx = _turn_f_df(x, alpha, beta, q3, rw, dt)[0]
            if fx < f_best or (np.isnan(fx) and not np.isnan(f_best)):
                best, f_best = x, fx
        out[i] = best
    return out


@_kernel
def _separated_run(p: Array, d: Array, run: float, others: Array, separation: float,
                   far_slack: float, backoff: float) -> float:
    """The group's rule on a step of a given length: along the ray p + s d (p, d (2,), d unit),
    the run at or below the wanted ``run`` nearest to it whose step keeps ``separation`` from
    every step of others (M, 2, 2) (NaN rows ignored) at every instant: ``run`` itself where it
    keeps it, else the lower end (moved ``backoff`` relative into the valid side) of the
    stretch of runs too close that holds it, through overlapping stretches; 0 where even
    standing is too close."""
    m = others.shape[0]
    lo, hi = np.empty(m), np.empty(m)
    for j in range(m):
        low, high = _near_interval(p[0], p[1], d[0], d[1], run, others[j, 0, 0],
                                   others[j, 0, 1], others[j, 1, 0], others[j, 1, 1],
                                   separation, far_slack)
        low = _max(low - backoff * (1 + abs(low)), 0.0)
        lo[j] = 0.0 if np.isnan(low) else low  # no interval: an empty one at 0
        hi[j] = 0.0 if np.isnan(high) else high
    s = run
    for _ in range(m):
        inside, lowest = False, np.inf
        for j in range(m):
            if s > lo[j] and s < hi[j]:
                inside, lowest = True, _min(lowest, lo[j])
        if not inside:
            break
        s = lowest
    return s


@_kernel
def keep_apart(xl: Array, xl_next: Array, xf: Array, xf_next: Array, separation: float,
               far_slack: float, backoff: float) -> Array:
    """``control.group_lead.GroupLeadPlanner.keep_apart``: the group's rule on predicted
    steps. In index order, follower i's step xf -> xf_next ((C, k, 4) each; xf_next cut in
    place) is cut where it would come closer than ``separation`` to her step (xl -> xl_next,
    (C, 4) each), to the cut steps of followers below him or to those above him standing
    (``_separated_run``). Returns which followers were cut: (C, k) bool."""
    c, k = xf.shape[0], xf.shape[1]
    cut = np.zeros((c, k), dtype=np.bool_)
    others = np.empty((k, 2, 2))
    p, d = np.empty(2), np.empty(2)
    for a in range(c):
        for i in range(k):
            p[0], p[1] = xf[a, i, 0], xf[a, i, 1]
            mx, my = xf_next[a, i, 0] - p[0], xf_next[a, i, 1] - p[1]
            length = np.hypot(mx, my)
            norm = _max(length, _EPS)
            d[0], d[1] = mx / norm, my / norm
            others[0, 0, 0], others[0, 0, 1] = xl[a, 0], xl[a, 1]
            others[0, 1, 0], others[0, 1, 1] = xl_next[a, 0], xl_next[a, 1]
            for j in range(k):
                if j == i:
                    continue
                row = j + 1 if j < i else j
                others[row, 0, 0], others[row, 0, 1] = xf[a, j, 0], xf[a, j, 1]
                ends = xf_next if j < i else xf  # below him: as cut; above: standing
                others[row, 1, 0], others[row, 1, 1] = ends[a, j, 0], ends[a, j, 1]
            run = _separated_run(p, d, length, others, separation, far_slack, backoff)
            if run < length:
                cut[a, i] = True
                xf_next[a, i, 0], xf_next[a, i, 1] = p[0] + run * d[0], p[1] + run * d[1]
    return cut


@_kernel
def group_step_slack(xl: Array, xl_next: Array, xf: Array, xf_next: Array, separation: float,
                     radius: float, scaled: Array, body: bool, kind: Array, centre: Array,
                     scale: Array, obstacle_radius: Array) -> Array:
    """``control.group_lead.GroupLeadPlanner.step_slack``: the safety slack [m] (C,) of her
    step xl -> xl_next ((C, 4) each) and the group's predicted steps xf -> xf_next ((C, k, 4)
    each) with error radius ``radius``: over the followers, the least of his least distance
    from her less ``separation`` and the radius and (with ``body``) of his swept body
    clearance less radius ``scaled`` (M,) per obstacle; then over the pairs of followers
    their least distance less ``separation``."""
    c, k, m = xf.shape[0], xf.shape[1], kind.shape[0]
    out = np.empty(c)
    for a in range(c):
        slack = np.inf
        for i in range(k):
            s = _moving_one(xl[a, 0], xl[a, 1], xl_next[a, 0], xl_next[a, 1], xf[a, i, 0],
                            xf[a, i, 1], xf_next[a, i, 0], xf_next[a, i, 1]) \
                - separation - radius
            if body:
                clear = np.inf
                for j in range(m):
                    clear = _min(clear, _swept_one(
                        xf[a, i, 0], xf[a, i, 1], xf_next[a, i, 0], xf_next[a, i, 1], kind[j],
                        centre[j, 0], centre[j, 1], scale[j, 0], scale[j, 1],
                        obstacle_radius[j]) - radius * scaled[j])
                s = _min(s, clear)
            slack = s if i == 0 else _min(slack, s)
        for i in range(k):
            for j in range(i + 1, k):
                gap = _moving_one(xf[a, i, 0], xf[a, i, 1], xf_next[a, i, 0], xf_next[a, i, 1],
                                  xf[a, j, 0], xf[a, j, 1], xf_next[a, j, 0], xf_next[a, j, 1])
                slack = _min(slack, gap - separation)
        out[a] = slack
    return out


@_kernel
def best_speed(p: Array, e: Array, a: Array, b: Array, v_max: float, lower: float,
               upper: float, kind: Array, centre: Array, scale: Array, big: Array,
               sep_lo: Array, sep_hi: Array, others: Array, separation: float,
               backoff: float) -> tuple[Array, Array]:
    """``sim.follower._best_speed``: the exact minimiser of J(v) = a v^2 + b v (a, b (B,)) over
    the valid speeds of the steps p -> p + v e (p, e (B, 2)), and whether it is valid:
    v (B,), feasible (B,). Candidates, in this order: 0, v_max, the vertex, the ray's interval
    ends (box, then each obstacle's entry and exit) and the separation intervals' ends
    (sep_lo, sep_hi (B, M'); M' = 0 for the paper's follower), each moved ``backoff``
    (relative) into its valid side, non-finite ones at 0, all clipped to [0, v_max]. A
    candidate is valid where its end point is (``_is_valid``) and its step keeps
    ``separation`` from every step of others (B, M', 2, 2) (NaN rows ignored); the first least
    J wins, as ``np.argmin`` picks."""
    n, m, m2 = p.shape[0], kind.shape[0], sep_lo.shape[1]
    cand = np.empty(5 + 2 * m + 2 * m2)
    v, feasible = np.empty(n), np.empty(n, dtype=np.bool_)
    for i in range(n):
        px, py, ex, ey = p[i, 0], p[i, 1], e[i, 0], e[i, 1]
        cand[0], cand[1] = 0.0, v_max
        cand[2] = -b[i] / (2.0 * a[i]) if a[i] > 0 else 0.0
        lo_x, hi_x = _box_interval(px, ex, lower, upper)
        lo_y, hi_y = _box_interval(py, ey, lower, upper)
        box_lo, box_hi = _max(lo_x, lo_y), _min(hi_x, hi_y)
        cand[3] = box_lo + backoff * (1 + abs(box_lo))
        cand[4] = box_hi + -backoff * (1 + abs(box_hi))
        for j in range(m):
            lo, hi = _obstacle_interval(px, py, ex, ey, kind[j], centre[j, 0], centre[j, 1],
                                        scale[j, 0], scale[j, 1], big[j])
            cand[5 + j] = lo + -backoff * (1 + abs(lo))
            cand[5 + m + j] = hi + backoff * (1 + abs(hi))
        for j in range(m2):
            lo, hi = sep_lo[i, j], sep_hi[i, j]
            cand[5 + 2 * m + j] = lo - backoff * (1 + abs(lo))
            cand[5 + 2 * m + m2 + j] = hi + backoff * (1 + abs(hi))
        best, j_best, ok_best = 0, np.inf, False
        for r in range(cand.shape[0]):
            c = _min(_max(cand[r] if np.isfinite(cand[r]) else 0.0, 0.0), v_max)
            cand[r] = c
            qx, qy = px + c * ex, py + c * ey
            ok = _is_valid(qx, qy, lower, upper, kind, centre, scale, big)
            if ok:
                for k in range(m2):
                    gap = _moving_one(px, py, qx, qy, others[i, k, 0, 0], others[i, k, 0, 1],
                                      others[i, k, 1, 0], others[i, k, 1, 1])
                    if not np.isnan(gap) and not gap >= separation:
                        ok = False
                        break
            cost = a[i] * (c * c) + b[i] * c if ok else np.inf
            if r == 0 or (not np.isnan(j_best) and (cost < j_best or np.isnan(cost))):
                best, j_best, ok_best = r, cost, ok
        v[i], feasible[i] = cand[best], ok_best
    return v, feasible
