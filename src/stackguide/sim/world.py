"""The simulated world, defined once: workspace, obstacles, unicycle, clearance, target.

Conventions (all lengths in workspace units, time in seconds):

* A robot state is ``x = [px, py, cos th, sin th]`` (shape ``(..., 4)``); a control is
  ``u = [v, w]`` (shape ``(..., 2)``), ``v`` the speed, ``w`` the turn rate.
* Euler unicycle with step ``dt``: the position moves along the *old* heading,
  ``p' = p + dt v d``, and the unit heading vector ``d`` is rotated by ``w dt``.
* Obstacle ``j`` has clearance ``c_j(p) = ||diag(1/sx, 1/sy)(p - centre)||_l - r - margin``;
  a position is collision-free when every ``c_j >= 0``.
* A position is valid when it lies in the closed box ``[lower, upper]^2`` and is collision-free.
* In continuous time a step is the straight segment between its two samples (Euler: the
  position moves first, along the old heading). Along it no robot may enter an obstacle's body
  (the ball itself, without the margin): ``swept_clearance``, the body clearance minimised over
  the segment in closed form. The box is convex, so a segment between two valid samples keeps
  it. Two robots moving linearly in time within a step keep ``separation`` (centre to centre)
  at every instant: ``min_distance_moving`` (and ``min_distance_moving_run`` when one of the
  two runs a known direction for a length known only to lie in an interval).

Numpy functions are batched over leading axes. ``*_sym`` functions build the same expressions in
casadi for the planners (one state, column vectors): each formula is written once, over vector
components and a ``sim.backend.Backend`` (``unicycle``, ``obstacle_clearance``);
``tests/test_world.py`` checks that both backends agree. The hot batched queries (ray intervals,
free runs, swept clearance, moving distance, the unicycle step) run as ``sim.compiled`` kernels
with the numpy arithmetic, bit for bit (``tests/test_compiled.py``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from stackguide.base.errors import require
from stackguide.base.frozen import freeze
from stackguide.base.lazy import lazy_module
from stackguide.sim.backend import CASADI, NUMPY, Backend, Sym, Value

compiled = lazy_module("stackguide.sim.compiled")  # numba: imported at first use

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

NORMS = ("l1", "l2", "linf")


@dataclass(frozen=True)
class Obstacle:
    """A norm ball ``||diag(1/scale)(p - centre)||_norm <= radius`` (before the margin); norm
    is one of ``NORMS``. Hydra sets it as ``world.obstacles[j]``."""

    centre: tuple[float, float] = (5.0, 5.0)
    radius: float = 1.0
    norm: str = "l2"
    scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        freeze(self)

    def check(self, key: str) -> None:
        """ConfigError naming ``key.<field>`` unless the obstacle is well-formed."""
        pair(f"{key}.centre", self.centre)
        require(self.norm in NORMS, f"{key}.norm", self.norm, f"one of {', '.join(NORMS)}")
        require(self.radius > 0, f"{key}.radius", self.radius, "a positive number")
        pair(f"{key}.scale", self.scale, positive=True)


def paper_obstacles() -> tuple[Obstacle, ...]:
    """The four obstacles of the paper (rectangle, two circles, diamond)."""
    return (
        Obstacle((2.5, 2.8), 1.0, "linf", (0.5, 1.2)),
        Obstacle((7.0, 2.0), 1.0, "l2"),
        Obstacle((2.0, 7.0), 1.0, "l2"),
        Obstacle((6.0, 8.0), 1.0, "l1"),
    )


@dataclass(frozen=True)
class World:
    """Workspace, obstacles, unicycle step and control bounds shared by both robots; the
    defaults are the paper's. Hydra merges ``conf/world`` into it (key ``world``)."""

    obstacles: tuple[Obstacle, ...] = field(default_factory=paper_obstacles)
    margin: float = 0.1
    lower: float = 0.1
    upper: float = 9.9
    target: tuple[float, float] = (9.0, 9.0)
    dt: float = 0.2
    v_max: float = 2.0
    w_max: float = 2.0
    separation: float = 0.2  # m: the least centre distance of two robots, along every step

    def __post_init__(self) -> None:
        freeze(self)

    def check(self, key: str = "world") -> None:
        """ConfigError naming the full key (``world.obstacles[0].norm``) unless every field is
        in range and the target is a valid position."""
        for j, ob in enumerate(self.obstacles):
            ob.check(f"{key}.obstacles[{j}]")
        require(self.margin >= 0, f"{key}.margin", self.margin, "a number >= 0")
        require(self.lower < self.upper, f"{key}.lower", self.lower,
                f"a number below {key}.upper={self.upper}")
        for name in ("dt", "v_max", "w_max"):
            require(getattr(self, name) > 0, f"{key}.{name}", getattr(self, name),
                    "a positive number")
        diagonal = float(np.sqrt(2.0) * (self.upper - self.lower))
        require(self.v_max * self.dt <= diagonal, f"{key}.v_max", self.v_max,
                f"a speed whose step v_max * dt={self.dt:g} is at most the box's diagonal "
                f"{diagonal:.3g}")
        require(self.w_max * self.dt <= np.pi, f"{key}.w_max", self.w_max,
                f"a turn rate whose step w_max * dt={self.dt:g} is at most pi (half a turn)")
        require(0 <= self.separation <= diagonal, f"{key}.separation", self.separation,
                f"a distance in [0, {diagonal:.3g}] m (the box's diagonal)")
        pair(f"{key}.target", self.target)
        check_valid_position(self, self.target, f"{key}.target")

    def fingerprint(self) -> dict:
        """What a learned model of the follower depends on, as plain JSON values: the fields
        his best response is computed from (obstacles, margin, box, target, dt, control
        bounds). A model records it; a planner refuses a model of another world."""
        return {"obstacles": [{"centre": [float(c) for c in ob.centre],
                               "radius": float(ob.radius), "norm": ob.norm,
                               "scale": [float(c) for c in ob.scale]} for ob in self.obstacles],
                "margin": float(self.margin), "lower": float(self.lower),
                "upper": float(self.upper), "target": [float(c) for c in self.target],
                "dt": float(self.dt), "v_max": float(self.v_max), "w_max": float(self.w_max)}

    # ------------------------------------------------------------------ numpy, batched
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Euler unicycle step. x (..., 4), u (..., 2) -> x' (..., 4)."""
        return unicycle_step(x, u, self.dt)

    def clearance(self, p: np.ndarray) -> np.ndarray:
        """Clearance of positions p (..., 2) to every obstacle, margin included: (..., M)."""
        p = np.asarray(p, dtype=float)
        out = np.empty((*p.shape[:-1], len(self.obstacles)))
        for j, ob in enumerate(self.obstacles):
            out[..., j] = obstacle_clearance(p[..., 0], p[..., 1], ob, self.margin, NUMPY)
        return out

    def min_clearance(self, p: np.ndarray) -> np.ndarray:
        """Smallest clearance over obstacles, (..., 2) -> (...); +inf without obstacles."""
        c = self.clearance(p)
        return c.min(axis=-1) if c.shape[-1] else np.full(c.shape[:-1], np.inf)

    def swept_clearance(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Smallest clearance to each obstacle's body (margin 0) along the straight segments
        p0 -> p1 (..., 2) each: (..., M); negative where a segment enters the body.

        Closed form: in scaled coordinates the segment is q(t) = a + t b, t in [0, 1], and
        its norm is convex in t. The l2 norm is smallest at the projection of the centre;
        the l1 and l_inf norms are piecewise linear, so their minimum is at an end or at a
        kink (a coordinate crossing 0, or |qx| = |qy|).
        """
        p0, p1 = np.broadcast_arrays(np.asarray(p0, dtype=float), np.asarray(p1, dtype=float))
        lead, arrays = p0.shape[:-1], self.obstacle_arrays
        out = compiled.swept_clearance(_rows(p0), _rows(p1), arrays.kind, arrays.centre,
                                       arrays.scale, arrays.radius)
        return out.reshape(*lead, len(self.obstacles))

    def min_swept_clearance(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """``swept_clearance`` minimised over the obstacles: (...,); +inf without obstacles."""
        return self.swept_clearance(p0, p1).min(axis=-1, initial=np.inf)

    def in_box(self, p: np.ndarray) -> np.ndarray:
        """True where p (..., 2) lies in the closed box [lower, upper]^2."""
        return np.all((p >= self.lower) & (p <= self.upper), axis=-1)

    def is_valid(self, p: np.ndarray) -> np.ndarray:
        """True where p (..., 2) is in the box and collision-free (clearance >= 0)."""
        p = np.asarray(p, dtype=float)
        return self.is_valid_xy(p[..., 0], p[..., 1])

    def is_valid_xy(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """``is_valid`` on separate coordinate arrays px, py of one shape (faster when large)."""
        ok = (np.asarray(px) >= self.lower) & (px <= self.upper) & (py >= self.lower) & (
            py <= self.upper)
        for ob in self.obstacles:
            # n - big >= 0 exactly when n >= big: a difference of distinct floats is nonzero
            ok &= scaled_norm(px, py, ob, NUMPY) >= ob.radius + self.margin
        return ok

    def distance_to_target(self, p: np.ndarray) -> np.ndarray:
        """Euclidean distance of p (..., 2) to the target: (...)."""
        return np.linalg.norm(p - np.asarray(self.target), axis=-1)

    def ray_free_intervals(self, p: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray, np.ndarray]:
        """Exact geometry of the ray ``p + t d`` (t >= 0 is not assumed).

        p, d: (B, 2). Returns ``(box_lo, box_hi, obs_lo, obs_hi)``: the ray is in the closed box
        for t in [box_lo, box_hi] (box_lo > box_hi when never), and inside obstacle j (clearance
        < 0) exactly for t in the open interval (obs_lo[:, j], obs_hi[:, j]) (empty when
        obs_lo >= obs_hi). Shapes (B,), (B,), (B, M), (B, M): views of one ``ray_ends`` array.
        """
        ends, m = self.ray_ends(p, d), len(self.obstacles)
        return ends[0], ends[1], ends[2:2 + m].T, ends[2 + m:].T

    def ray_ends(self, p: np.ndarray, d: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``ray_free_intervals`` as one array (2 + 2M, B), written to ``out`` if given: rows
        box_lo, box_hi, obs_lo (M rows), obs_hi (M rows). p, d: (B, 2)."""
        m, arrays = len(self.obstacles), self.obstacle_arrays
        out = np.empty((2 + 2 * m, len(p))) if out is None else out
        compiled.ray_ends(_rows(p), _rows(d), float(self.lower), float(self.upper), arrays.kind,
                          arrays.centre, arrays.scale, arrays.big, out)
        return out

    @cached_property
    def obstacle_arrays(self) -> compiled.ObstacleArrays:
        """The obstacles as the compiled kernels take them."""
        return compiled.ObstacleArrays.of(self.obstacles, self.margin)

    def max_free_step(self, p: np.ndarray, d: np.ndarray, t_max: float) -> np.ndarray:
        """Largest t in [0, t_max] such that ``p + s d`` is valid for every s in [0, t].

        p must be valid. p, d: (B, 2) -> (B,). The returned t is backed off by a relative 1e-9
        from the first boundary, and halved where the end point still fails ``is_valid`` (the
        entry root of a ray that grazes an obstacle is ill-conditioned: off by more than that
        back-off), so the end point is valid in floating point too.
        """
        arrays = self.obstacle_arrays
        return compiled.max_free_step(_rows(p), _rows(d), float(t_max), float(self.lower),
                                      float(self.upper), arrays.kind, arrays.centre,
                                      arrays.scale, arrays.big)

    # ------------------------------------------------------------------ casadi, symbolic
    def step_sym(self, x: Sym, u: Sym) -> Sym:
        """Symbolic Euler step: x (4, 1), u (2, 1) casadi expressions -> (4, 1)."""
        return CASADI.stack(unicycle(CASADI.split(x), CASADI.split(u), self.dt, CASADI))

    def clearance_sym(self, p: Sym) -> Sym:
        """Exact (non-smooth) symbolic clearance of a position p (2, 1): (M, 1)."""
        return ca.vertcat(*[obstacle_clearance(p[0], p[1], ob, self.margin, CASADI)
                            for ob in self.obstacles])


def min_distance_moving(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray,
                        b1: np.ndarray) -> np.ndarray:
    """Smallest distance over one step between two points moving linearly in time, from a0 to
    a1 and from b0 to b1 ((..., 2) each): (...,). Closed form: their difference is affine in
    time, nearest the origin at its projection."""
    points = [np.asarray(v, dtype=float) for v in (a0, a1, b0, b1)]
    if any(v.shape != points[0].shape for v in points):
        points = np.broadcast_arrays(*points)
    return compiled.min_distance_moving(*(_rows(v) for v in points)).reshape(
        points[0].shape[:-1])


def _rows(v: np.ndarray) -> np.ndarray:
    """v (..., 2) float as a C-contiguous array (n, 2), the kernels' layout."""
    return np.ascontiguousarray(np.asarray(v, dtype=float).reshape(-1, 2))


def min_distance_moving_run(a0: np.ndarray, a1: np.ndarray, p: np.ndarray, d: np.ndarray,
                            run_lo: np.ndarray, run_hi: np.ndarray) -> np.ndarray:
    """Smallest distance over one step between a point moving linearly from a0 to a1 and one
    moving linearly from p to p + s d, for every run s in [run_lo, run_hi] ((..., 2) points and
    directions, (...,) runs): (...,). At time tau their difference is a0 - p + tau (a1 - a0)
    - (tau s) d, affine in (tau, tau s) over a triangle, so the set of differences is the
    triangle with vertices a0 - p, a1 - p - run_lo d, a1 - p - run_hi d, and the answer is its
    distance from the origin (0 inside; with run_lo = run_hi, ``min_distance_moving``)."""
    a0, a1, p, d = (np.asarray(v, dtype=float) for v in (a0, a1, p, d))
    lo, hi = np.asarray(run_lo, dtype=float)[..., None], np.asarray(run_hi, dtype=float)[..., None]
    corners = (a0 - p, a1 - p - lo * d, a1 - p - hi * d)
    edges = [(corners[i], corners[(i + 1) % 3]) for i in range(3)]
    # the origin's side of each edge: the same strict sign for all three means inside
    sides = np.stack([u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0] for u, v in edges])
    inside = (sides > 0).all(axis=0) | (sides < 0).all(axis=0)
    nearest = np.min([min_distance_moving(u, v, np.zeros_like(u), np.zeros_like(v))
                      for u, v in edges], axis=0)
    return np.where(inside, 0.0, nearest)


def fingerprint_sha256(fingerprint: dict) -> str:
    """The sha256 (hex) of a ``World.fingerprint`` in canonical JSON (sorted keys)."""
    text = json.dumps(fingerprint, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def pair(key: str, value: Sequence[float], positive: bool = False,
         what: str = "a list of 2 numbers") -> tuple[float, float]:
    """The 2-list ``value`` of config key ``key`` as a tuple of finite floats; ``what`` names
    the expected value when the length is wrong."""
    require(len(value) == 2, key, list(value), what)
    out = (float(value[0]), float(value[1]))
    require(all(np.isfinite(out)), key, list(value), "finite numbers")
    if positive:
        require(min(out) > 0, key, list(value), "positive numbers")
    return out


def check_valid_position(world: World, p: ArrayLike, key: str) -> None:
    """ConfigError naming ``key`` unless position p (2,) is in the box and collision-free."""
    p = np.asarray(p, dtype=float)
    require(bool(world.in_box(p)), key, p.tolist(),
            f"a position inside the box [{world.lower}, {world.upper}]^2")
    clear = world.clearance(p)
    if clear.size == 0:  # a world without obstacles
        return
    j = int(np.argmin(clear))
    require(bool(clear[j] >= 0), key, p.tolist(),
            f"a collision-free position (it lies inside obstacle {j + 1} with its margin, "
            f"clearance {clear[j]:.3f})")


def heading_state(px: ArrayLike, py: ArrayLike, theta: ArrayLike) -> np.ndarray:
    """[px, py, th] (angles in radians) -> the 4-D state [px, py, cos th, sin th]."""
    px, py, theta = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (px, py, theta)))
    return np.stack([px, py, np.cos(theta), np.sin(theta)], axis=-1)


def unicycle_step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Euler unicycle step with the heading rotated exactly. x (..., 4), u (..., 2) -> (..., 4):
    ``unicycle``'s formula, compiled (``compiled.unicycle_step``, bit for bit the numpy
    backend's)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    lead = x.shape[:-1]
    if u.shape[:-1] != lead:
        lead = np.broadcast_shapes(lead, u.shape[:-1])
        x, u = np.broadcast_to(x, (*lead, 4)), np.broadcast_to(u, (*lead, 2))
    out = compiled.unicycle_step(np.ascontiguousarray(x.reshape(-1, 4)),
                                 np.ascontiguousarray(u.reshape(-1, 2)), float(dt))
    return out.reshape(*lead, 4)


def unicycle(x: list, u: list, dt: float, b: Backend) -> list:
    """The Euler unicycle step on components: x = [px, py, cos th, sin th], u = [v, w] -> x'.

    The position moves along the old heading; the heading is rotated by w dt exactly."""
    px, py, c0, s0 = x
    v, w = u
    c, s = b.cos(w * dt), b.sin(w * dt)
    return [px + dt * v * c0, py + dt * v * s0, c * c0 - s * s0, s * c0 + c * s0]


# ---------------------------------------------------------------------- per-obstacle geometry
def scaled_norm(px: Value, py: Value, ob: Obstacle, b: Backend) -> Value:
    """||diag(1/scale)(p - centre)||_norm for coordinates px, py (arrays of one shape, or
    casadi scalars).

    Skips what cannot change a bit: dividing by a unit scale, and |z| before squaring."""
    zx, zy = px - ob.centre[0], py - ob.centre[1]
    if ob.scale[0] != 1.0:
        zx = zx / ob.scale[0]
    if ob.scale[1] != 1.0:
        zy = zy / ob.scale[1]
    if ob.norm == "l2":
        return b.sqrt(zx * zx + zy * zy)
    zx, zy = b.abs(zx), b.abs(zy)
    return zx + zy if ob.norm == "l1" else b.maximum(zx, zy)


def obstacle_clearance(px: Value, py: Value, ob: Obstacle, margin: float, b: Backend) -> Value:
    """Exact clearance of positions px, py to one obstacle, margin included (shape of px)."""
    return scaled_norm(px, py, ob, b) - (ob.radius + margin)
