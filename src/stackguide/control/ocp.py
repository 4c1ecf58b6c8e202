"""The leader's horizon problem, shared by every planner, and the solver machinery around it.

Over the horizon T the leader chooses u^L_0..u^L_{T-1}; her states follow by single shooting of
the Euler unicycle from the current x^L_0. The paper's objective (stage costs for t = 0..T-1 and
the terminal cost at T, see ``LeaderHorizon.cost``) drops its t = 0 state terms, which are
constants of the problem, so a planner minimises

    sum_{t=0}^{T-1} u_t^T R u_t + sum_{t=1}^{T} ||p^L_t - p^F_t||^2_Q1 + ||p^L_t - target||^2_Q2

where p^F_t is the planner's prediction of the follower (a learned model, or the model-based
follower) and Q2 is a parameter: ``q_target_near`` when the current leader-follower distance is
at most ``switch_distance`` (head to the destination), else ``q_target_far`` (return to the
follower). With ``target_cost = "geodesic"`` (ours, not the paper's) the target term is
mean(Q2) d(p^L_t)^2 instead, d the shortest obstacle-free path length to the destination
(``leader.DistanceField`` on a grid of ``field_spacing``, smoothed by a cubic B-spline): the
straight-line term has local minima behind every obstacle that faces the destination.
For t = 1..T the leader keeps the smooth outer obstacle stand-in
(``planners.shapes``) and the box, both with an extra ``safety_margin``, so a solution that
meets them to solver tolerance is valid under the exact clearance.

Each problem is built once as a parametric casadi NLP (decision variables laid out step by
step, see :class:`HorizonNLP`) and solved at every step warm-started from the previous solution
shifted by one step, primal and dual. Solver candidates are named in
``control.problem.SOLVERS``. A solver compiled with casadi's jit is compiled once per problem
and loaded from the jit cache afterwards (``control.jit_cache``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import os
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from stackguide.base.interrupts import raise_if_interrupted
from stackguide.control import jit_cache
from stackguide.control.problem import SOLVERS, LeaderSpec, SolverSpec
from stackguide.sim.backend import CASADI
from stackguide.sim.shapes import smooth_clearance_sym
from stackguide.sim.world import World

log = logging.getLogger(__name__)


@functools.lru_cache(maxsize=4)
def geodesic_distance_sym(world: World, spacing: float) -> ca.Function:
    """The smooth geodesic distance to ``world.target`` as a casadi Function (2, 1) -> (1, 1);
    built once per world and grid (a Dijkstra pass and a B-spline fit, ~0.1 s at 0.1 m)."""
    from stackguide.sim.leader import DistanceField

    return DistanceField.compute(world, spacing=spacing, clearance=0.0).smooth_sym()


class LeaderHorizon:
    """Symbolic leader part of a planner: states, safety rows and cost over the horizon.

    ``xl0`` (4, 1) and ``u`` (2T, 1) are casadi SX symbols, u = [v_0, w_0, v_1, w_1, ...].
    """

    def __init__(self, world: World, spec: LeaderSpec, xl0: ca.SX, u: ca.SX) -> None:
        self.world, self.spec, self.u = world, spec, u
        self.states = [xl0]  # x^L_0 .. x^L_T, each (4, 1)
        for t in range(spec.horizon):
            self.states.append(world.step_sym(self.states[-1], self.control(t)))

    def control(self, t: int) -> ca.SX:
        """u^L_t (2, 1)."""
        return self.u[2 * t:2 * t + 2]

    def rows(self, t: int) -> tuple[ca.SX, np.ndarray, np.ndarray]:
        """Safety rows of x^L_t (t = 1..T): (M + 2, 1) and their bounds (M + 2,) each."""
        w, eps = self.world, self.spec.safety_margin
        p = self.states[t][:2]
        m = len(w.obstacles)
        g = ca.vertcat(smooth_clearance_sym(w, p, self.spec.stand_in_order, "outer"), p)
        lb = np.concatenate([np.full(m, eps), np.full(2, w.lower + eps)])
        ub = np.concatenate([np.full(m, np.inf), np.full(2, w.upper - eps)])
        return g, lb, ub

    def residuals(self, pf: list, q_target: ca.SX) -> ca.SX:
        """The objective as a sum of squares, f = ||r||^2, for predicted follower positions
        pf[t-1] = p^F_t (2, 1), t = 1..T, and the Q2 diagonal q_target (2, 1) (a parameter):
        r = [sqrt(R) u_t; sqrt(Q1) (p^L_t - p^F_t); sqrt(Q2) (p^L_t - target)], the last block
        sqrt(mean(Q2)) d(p^L_t) for the geodesic target cost."""
        s = self.spec
        sqrt_q1 = ca.sqrt(ca.DM(s.q_follower))
        geodesic = s.target_cost == "geodesic"
        if geodesic:
            distance = geodesic_distance_sym(self.world, s.field_spacing)
            sqrt_q2 = ca.sqrt(ca.sum1(q_target) / 2)
        else:
            sqrt_q2, target = ca.sqrt(q_target), ca.DM(self.world.target)
        r = [CASADI.stack(s.control_residual(CASADI.split(self.control(t))))
             for t in range(s.horizon)]
        for t in range(1, s.horizon + 1):
            pl = self.states[t][:2]
            r += [sqrt_q1 * (pl - pf[t - 1]),
                  sqrt_q2 * (distance(pl) if geodesic else pl - target)]
        return ca.vertcat(*r)

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box of u (2T,): v in [0, v_max], w in [-w_max, w_max]."""
        return control_box(self.world, self.spec.horizon)


def control_box(world: World, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (2T,) of controls laid out [v_0, w_0, v_1, w_1, ...]."""
    return (np.tile([0.0, -world.w_max], horizon), np.tile([world.v_max, world.w_max], horizon))


@dataclass
class HorizonNLP:
    """A parametric NLP laid out step by step, so a solution can be shifted by one step.

    ``x`` stacks blocks; block i holds T steps of ``x_widths[i]`` entries each. ``g`` holds T
    steps of ``g_width`` rows each. Bounds are numpy vectors of matching lengths.
    """

    x: ca.SX
    p: ca.SX
    residuals: ca.SX
    g: ca.SX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    horizon: int
    x_widths: tuple[int, ...]
    g_width: int

    @property
    def f(self) -> ca.SX:
        """The objective ||residuals||^2."""
        return ca.sumsqr(self.residuals)

    def gauss_newton_hessian(self) -> ca.Function:
        """Hessian of the Lagrangian as casadi's sqpmethod takes it (``hess_lag``), with the
        Gauss-Newton approximation 2 sigma J_r^T J_r of the objective and no constraint
        curvature: positive semi-definite, so every QP is convex."""
        sigma, lam = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.g.shape[0])
        jac = ca.jacobian(self.residuals, self.x)
        return ca.Function("nlp_hess_l", [self.x, self.p, sigma, lam],
                           [2 * sigma * (jac.T @ jac)], ["x", "p", "lam_f", "lam_g"],
                           ["hess_gamma_x_x"])

    def shift(self, x: np.ndarray, lam_x: np.ndarray,
              lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Drop the first step of every block and repeat the last one."""
        return (_shift_blocks(x, self.x_widths, self.horizon),
                _shift_blocks(lam_x, self.x_widths, self.horizon),
                _shift_blocks(lam_g, (self.g_width,), self.horizon))


def _shift_blocks(v: np.ndarray, widths: tuple[int, ...], horizon: int) -> np.ndarray:
    out, start = [], 0
    for w in widths:
        block = v[start:start + w * horizon].reshape(horizon, w)
        out.append(np.concatenate([block[1:], block[-1:]]).ravel())
        start += w * horizon
    return np.concatenate(out)


@dataclass
class SolveResult:
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    success: bool
    status: str
    iterations: int
    seconds: float


def solver_options(spec: SolverSpec, nlp: HorizonNLP) -> tuple[str, dict]:
    """casadi plugin name and options of a solver candidate.

    ``sqp_*``: casadi's SQP (sqpmethod) with the named QP solver and the exact Hessian of the
    Lagrangian, regularised where indefinite; ``_gn``: the Gauss-Newton Hessian instead
    (``HorizonNLP.gauss_newton_hessian``).
    ``ipopt``: interior point, cold start each call; ``ipopt_warm``: warm-started primal and
    dual with a small initial barrier. ``fatrop``: interior point (no stage structure used).
    """
    opts: dict = {"print_time": False}
    if spec.jit:
        opts |= {"jit": True, "compiler": "shell", "jit_temp_suffix": True,
                 "jit_cleanup": False, "jit_options": {"flags": [jit_cache.optimisation_flag()],
                                                 "cleanup": False}}
    sqp = {"print_header": False, "print_iteration": False, "print_status": False,
           "max_iter": spec.max_iter, "tol_pr": spec.tol, "tol_du": spec.tol}
    if spec.name.endswith("_gn"):
        sqp["hess_lag"] = nlp.gauss_newton_hessian()
    else:
        sqp["convexify_strategy"] = "regularize"  # every QP convex: H + (margin - eig_min) I
    if spec.name.startswith("sqp_qpoases"):
        return "sqpmethod", opts | sqp | {
            "qpsol": "qpoases", "qpsol_options": {"printLevel": "none", "error_on_fail": False}}
    if spec.name == "sqp_osqp":
        return "sqpmethod", opts | sqp | {
            "qpsol": "osqp", "qpsol_options": {
                "error_on_fail": False, "warm_start_primal": True, "warm_start_dual": True,
                "osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "polish": False,
                         "max_iter": 20000}}}
    ipopt = {"ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": spec.max_iter,
             "ipopt.tol": spec.tol, "ipopt.max_wall_time": 5.0}
    if spec.name == "ipopt":
        return "ipopt", opts | ipopt
    if spec.name == "ipopt_warm":
        return "ipopt", opts | ipopt | {"ipopt.warm_start_init_point": "yes",
                                        "ipopt.mu_init": 1e-4,
                                        "ipopt.warm_start_bound_push": 1e-6,
                                        "ipopt.warm_start_mult_bound_push": 1e-6}
    if spec.name == "fatrop":
        return "fatrop", opts | {"structure_detection": "none", "fatrop": {
            "print_level": 0, "max_iter": spec.max_iter, "tol": spec.tol}}
    raise ValueError(f"unknown solver {spec.name!r}, expected one of {SOLVERS}")


class HorizonSolver:
    """An NLP built once; called with parameters and a warm start. With ``spec.jit`` the
    compiled solver comes from the jit cache (``planners.jit_cache``) when it holds the problem
    (``cache_hit``), else it is compiled and stored there."""

    def __init__(self, nlp: HorizonNLP, spec: SolverSpec, name: str) -> None:
        plugin, opts = solver_options(spec, nlp)
        problem = {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}
        start = time.perf_counter()
        with _c_stdout_silenced():  # qpOASES prints its licence banner on construction
            if spec.jit:
                self._solver, self.cache_hit = jit_cache.nlpsol(name, plugin, problem, opts,
                                                                jit_cache.cache_dir())
            else:
                self._solver, self.cache_hit = ca.nlpsol(name, plugin, problem, opts), False
        self.build_seconds = time.perf_counter() - start
        self.nlp, self.spec = nlp, spec
        log.debug("built %s with %s (jit %s, cached %s) in %.2f s", name, spec.name, spec.jit,
                  self.cache_hit, self.build_seconds)

    def __call__(self, p: np.ndarray, x0: np.ndarray, lam_x0: np.ndarray,
                 lam_g0: np.ndarray) -> SolveResult:
        n = self.nlp
        with _c_stdout_silenced():
            start = time.perf_counter()
            sol = self._solver(x0=x0, p=p, lbx=n.lbx, ubx=n.ubx, lbg=n.lbg, ubg=n.ubg,
                               lam_x0=lam_x0, lam_g0=lam_g0)
            seconds = time.perf_counter() - start
        raise_if_interrupted()  # CasADi turns a signal during the solve into a failed solve
        stats = self._solver.stats()
        x = np.asarray(sol["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        return SolveResult(x, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(),
                           ok, str(stats.get("return_status", "")),
                           int(stats.get("iter_count", -1)), seconds)


_DEVNULL: int | None = None


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """Send what C code writes to file descriptor 1 to /dev/null for the block (qpOASES prints
    its banner, and messages about infeasible QPs, whatever its print level). A few us."""
    global _DEVNULL
    if _DEVNULL is None:
        _DEVNULL = os.open(os.devnull, os.O_WRONLY)
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(_DEVNULL, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@dataclass(frozen=True)
class Plan:
    """A planner's answer for one step.

    ul (T, 2) leader controls; ``success`` the solver's verdict (a failed plan must not be
    applied); ``solve_time`` in seconds (the solver calls only, the fallback's included);
    ``iterations`` of the solver(s), their ``status`` text, whether the fallback solver was
    needed. The predictions ``xl`` (T+1, 4), her states from the current one, and ``xf``
    (T+1, 4), the follower's (row 0: the state planned from), are computed on first access:
    the loop needs only the controls.
    """

    ul: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time: float
    fallback: bool = False
    predict: Callable[[], tuple[np.ndarray, np.ndarray]] | None = field(default=None,
                                                                         repr=False)

    @functools.cached_property
    def _predictions(self) -> tuple[np.ndarray, np.ndarray]:
        if self.predict is None:
            raise ValueError("this plan carries no predictions")
        return self.predict()

    @property
    def xl(self) -> np.ndarray:
        return self._predictions[0]

    @property
    def xf(self) -> np.ndarray:
        return self._predictions[1]


class HorizonPlanner(ABC):
    """A planner that solves a :class:`HorizonNLP` every step, warm-started.

    Subclasses build the NLP (variables start with the leader's controls u (2T,)) and say how
    to turn the current states into parameters, how to guess a first solution and how to read
    the predicted follower off a solution.
    """

    label = "planner"

    def __init__(self, world: World, leader: LeaderSpec, solver: SolverSpec,
                 nlp: HorizonNLP) -> None:
        if solver.jit and leader.target_cost == "geodesic":
            # the B-spline's 10^4 coefficients are compiled into every derivative: 76 s of gcc
            # for the baseline, for a gain of a few ms per step (docs/results.md)
            log.info("%s: jit skipped for the geodesic target cost", self.label)
            solver = dataclasses.replace(solver, jit=False)
        self.world, self.leader, self.solver_spec = world, leader, solver
        self.nlp = nlp
        self.solver = HorizonSolver(nlp, solver, self.label)
        self.fallback = None
        if solver.fallback:
            spec = SolverSpec(solver.fallback, False, solver.max_iter, solver.tol)
            self.fallback = HorizonSolver(nlp, spec, f"{self.label}_fallback")
        self._warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def horizon(self) -> int:
        return self.leader.horizon

    def reset(self) -> None:
        """Forget the warm start (call before a new run)."""
        self._warm = None

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        """Plan from the leader's state xl (4,) and the follower's (observed) state xf (4,)."""
        xl, xf = np.asarray(xl, dtype=float), np.asarray(xf, dtype=float)
        p = self.parameters(xl, xf, self.leader.q_target(xl, xf))
        if self._warm is None:
            x0 = self.initial_guess(xl, xf)
            warm = (x0, np.zeros_like(x0), np.zeros(len(self.nlp.lbg)))
        else:
            warm = self._warm
        res = self.solver(p, *warm)
        used_fallback = not res.success and self.fallback is not None
        if used_fallback:
            first, res = res, self.fallback(p, *warm)
            res.status = f"{first.status}; fallback: {res.status}"
            res.iterations += first.iterations
            res.seconds += first.seconds
        # next warm start: the solver's answer shifted by one step, also after a failure (an
        # unconverged iterate is usually closer than the previous plan; a cold problem keeps
        # converging over the next steps instead of restarting from the same guess)
        answer = (res.x, res.lam_x, res.lam_g)
        finite = all(np.isfinite(a).all() for a in answer)
        self._warm = self.nlp.shift(*(answer if finite else warm))
        t = self.horizon
        lo, hi = control_box(self.world, t)
        ul = np.clip(res.x[:2 * t], lo, hi).reshape(t, 2)

        def predict(x: np.ndarray = res.x) -> tuple[np.ndarray, np.ndarray]:
            xl_pred = rollout(self.world, xl, ul)
            return xl_pred, self.predict_follower(xl_pred, xf, x)

        return Plan(ul, res.success, res.status, res.iterations, res.seconds, used_fallback,
                    predict)

    @abstractmethod
    def parameters(self, xl: np.ndarray, xf: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        """The NLP's parameter vector for the current states and the Q2 diagonal."""

    @abstractmethod
    def initial_guess(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """A first value of the decision variables when there is no warm start."""

    @abstractmethod
    def predict_follower(self, xl_pred: np.ndarray, xf: np.ndarray,
                         x: np.ndarray) -> np.ndarray:
        """Predicted follower states (T+1, 4) of solution x, from xf and the leader's xl_pred."""


def rollout(world: World, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States (K+1, 4) of a robot from x0 (4,) under controls u (K, 2)."""
    out = [np.asarray(x0, dtype=float)]
    for uk in u:
        out.append(world.step(out[-1], uk))
    return np.stack(out)
