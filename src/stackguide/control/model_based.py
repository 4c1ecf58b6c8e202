"""The model-based baseline (paper eq. 5): the leader knows the follower's cost.

Each of the follower's T myopic problems is replaced by the stationarity condition of his full
cost (heading alignment included) plus a log barrier over all his constraints g >= 0,

    J~(u; x^F_t, x^L_{t+1}) = J^F(u; x^F_t, x^L_{t+1}) - mu * sum_i ln_tau(g_i(u)),
    grad_u J~(u^F_t; x^F_t, x^L_{t+1}) = 0,   x^F_{t+1} = f(x^F_t, u^F_t),   t = 0..T-1,

with g = (the four obstacles' clearances of his next position, the four sides of the box, the
four control bounds v >= 0, v <= v_max, w >= -w_max, w <= w_max). Two choices keep this
well-defined wherever the real follower can be, and both are measured in docs/results.md:

* The obstacles enter through the *inner* smooth stand-in (``planners.shapes``): its obstacle
  region lies inside the true one, so every position the real follower may occupy is in the
  barrier's domain. (The outer stand-in would put a follower who rides an obstacle boundary,
  as the exact best response does, outside the domain: the condition has no solution.)
* ``ln_tau`` is the logarithm for g >= tau and its second-order Taylor extension below
  (the relaxed barrier of Feller & Ebenbauer): exact where g >= tau, C^2, finite everywhere.
  With the plain logarithm, a follower stopped on a boundary heading into it leaves the
  condition only a sliver v in (0, ~1e-3) of solutions, and the NLP becomes ill-conditioned.

The decision variables are the leader's controls and the follower's predicted controls,
[u^L (2T,); u^F (2T,)]; derivatives are casadi's, exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stackguide.base.errors import require
from stackguide.control.ocp import (
    HorizonNLP,
    HorizonPlanner,
    LeaderHorizon,
    control_box,
    rollout,
)
from stackguide.control.problem import LeaderSpec, SolverSpec, stand_in_order
from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.shapes import smooth_clearance_sym
from stackguide.sim.world import World


@dataclass(frozen=True)
class BarrierSpec:
    """Barrier weight mu (the paper's 1/mu; equal at 1), relaxation threshold tau, and the
    order of the inner obstacle stand-in."""

    mu: float = 1.0
    relax: float = 0.01
    stand_in_order: int = 16

    def check(self, key: str = "planner.barrier") -> None:
        require(np.isfinite(self.mu) and self.mu > 0, f"{key}.mu", self.mu, "a positive number")
        require(BARRIER_MU[0] <= self.mu <= BARRIER_MU[1], f"{key}.mu", self.mu,
                f"a barrier weight in [{BARRIER_MU[0]:g}, {BARRIER_MU[1]:g}]")
        require(0 < self.relax < 1, f"{key}.relax", self.relax, "a number in (0, 1)")
        # below it the quadratic extension's (g - tau)^2 / tau^2 overflows the solvers' scale
        require(self.relax >= MIN_RELAX, f"{key}.relax", self.relax,
                f"a number in [{MIN_RELAX:g}, 1)")
        stand_in_order(f"{key}.stand_in_order", self.stand_in_order)


BARRIER_MU = (1e-6, 1e3)  # the barrier's weight: the paper's 1/mu = 1
MIN_RELAX = 1e-6


def relaxed_log(g: ca.SX, tau: float) -> ca.SX:
    """ln(g) for g >= tau, else ln(tau) + (g - tau)/tau - (g - tau)^2 / (2 tau^2) (casadi)."""
    below = ca.log(tau) + (g - tau) / tau - (g - tau) ** 2 / (2 * tau**2)
    return ca.if_else(g >= tau, ca.log(ca.fmax(g, tau)), below)


def follower_constraints_sym(world: World, barrier: BarrierSpec, u: ca.SX, xf: ca.SX) -> ca.SX:
    """The follower's constraints g(u) >= 0 from state xf (4, 1) under control u (2, 1): (12, 1)
    = obstacles (inner stand-in), box sides (x - lo, hi - x, y - lo, hi - y), control bounds
    (v, v_max - v, w + w_max, w_max - w)."""
    p = world.step_sym(xf, u)[:2]
    return ca.vertcat(
        smooth_clearance_sym(world, p, barrier.stand_in_order, "inner"),
        p[0] - world.lower, world.upper - p[0], p[1] - world.lower, world.upper - p[1],
        u[0], world.v_max - u[0], u[1] + world.w_max, world.w_max - u[1])


def barrier_cost_sym(world: World, cost: FollowerCost, barrier: BarrierSpec, u: ca.SX,
                     xf: ca.SX, xl_next: ca.SX) -> ca.SX:
    """J~ of the follower's control u (2, 1) from xf (4, 1) against the leader's next state
    xl_next (4, 1): his cost J^F plus the barrier (casadi scalar)."""
    g = follower_constraints_sym(world, barrier, u, xf)
    return (cost.evaluate_sym(world, xf, xl_next, u)
            - barrier.mu * ca.sum1(relaxed_log(g, barrier.relax)))


class ModelBasedPlanner(HorizonPlanner):
    """The baseline planner; ``follower`` is the cost the leader believes he has."""

    label = "model_based"

    def __init__(self, world: World, leader: LeaderSpec, solver: SolverSpec,
                 follower: FollowerCost, barrier: BarrierSpec) -> None:
        self.follower, self.barrier = follower, barrier
        t = leader.horizon
        ul, uf = ca.SX.sym("ul", 2 * t), ca.SX.sym("uf", 2 * t)
        xl0, xf0, q2 = ca.SX.sym("xl0", 4), ca.SX.sym("xf0", 4), ca.SX.sym("q_target", 2)
        part = LeaderHorizon(world, leader, xl0, ul)
        # the stationarity condition as a function, inlined at each step
        us, xs, xls = ca.SX.sym("u", 2), ca.SX.sym("xf", 4), ca.SX.sym("xl_next", 4)
        stationarity = ca.Function("stationarity", [us, xs, xls], [ca.gradient(
            barrier_cost_sym(world, follower, barrier, us, xs, xls), us)])
        xf, pf, g, lbg, ubg = xf0, [], [], [], []
        for k in range(t):
            u_k = uf[2 * k:2 * k + 2]
            rows, lo, hi = part.rows(k + 1)
            g += [stationarity(u_k, xf, part.states[k + 1]), rows]
            lbg += [np.zeros(2), lo]
            ubg += [np.zeros(2), hi]
            xf = world.step_sym(xf, u_k)
            pf.append(xf[:2])
        lbx, ubx = control_box(world, t)
        nlp = HorizonNLP(
            x=ca.vertcat(ul, uf), p=ca.vertcat(xl0, xf0, q2), residuals=part.residuals(pf, q2),
            g=ca.vertcat(*g), lbx=np.concatenate([lbx, lbx]), ubx=np.concatenate([ubx, ubx]),
            lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), horizon=t, x_widths=(2, 2),
            g_width=2 + len(lo))
        super().__init__(world, leader, solver, nlp)

    def parameters(self, xl: np.ndarray, xf: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        # the follower's barrier is undefined outside the free space: FATROP never returns
        # from such a problem (found with noisy observations near an obstacle)
        if not self.world.is_valid(np.asarray(xf[:2])):
            raise ValueError(f"model-based planner: the follower position {list(xf[:2])} is "
                             "not valid (inside an obstacle's margin or outside the box)")
        return np.concatenate([xl, xf, q_target])

    def initial_guess(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """The leader stands still; the follower's exact best responses to that."""
        t = self.horizon
        uf = np.empty((t, 2))
        for k in range(t):
            u, ok = best_response(xf[None], xl[None], self.follower, self.world)
            uf[k] = u[0] if ok[0] else 0.0
            xf = self.world.step(xf, uf[k])
        return np.concatenate([np.zeros(2 * t), uf.ravel()])

    def predict_follower(self, xl_pred: np.ndarray, xf: np.ndarray,
                         x: np.ndarray) -> np.ndarray:
        t = self.horizon
        return rollout(self.world, xf, x[2 * t:].reshape(t, 2))
