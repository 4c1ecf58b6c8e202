"""The learned-model planner (paper eq. 10) for any ``FollowerModel``.

The follower is predicted by the model from z_0 = lift(x^F_0), the only place the embedding
enters: z_{t+1} = step(z_t, x^L_t, u^L_t), p^F_t = z_t[:2] (the ``FollowerModel`` convention
x^F = z[:4]).

* Linear models (``model.linear()`` gives A, B1, B2: Koopman, EDMDc, DMD) are condensed: with
  z_0 known, the predicted positions are affine in the leader's states and controls,

      p^F_{1..T} = G z_0 + H1 [x^L_0; ..; x^L_{T-1}] + H2 [u^L_0; ..; u^L_{T-1}],

  G (2T, nz), H1 (2T, 4T), H2 (2T, 2T) computed once from the matrices. The NLP's parameters
  are x^L_0, the Q2 diagonal and the vector G z_0 (2T,), computed per step in numpy, so the NLP
  has the same size whatever the lifted dimension: 2T leader controls, (M + 2) T safety rows.
* Nonlinear models (the NN) are composed T times symbolically through ``model.step_sym``; the
  parameters are x^L_0, Q2 and z_0.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stackguide.control.ocp import (
    HorizonNLP,
    HorizonPlanner,
    LeaderHorizon,
)
from stackguide.control.problem import LeaderSpec, SolverSpec
from stackguide.models.base import FollowerModel, LinearLift
from stackguide.sim.world import World


def condense(lin: LinearLift, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G (2T, nz), H1 (2T, 4T), H2 (2T, 2T) with p^F_{1..T} = G z0 + H1 XL + H2 UL.

    XL stacks x^L_0..x^L_{T-1}, UL stacks u^L_0..u^L_{T-1}; rows 2(t-1), 2(t-1)+1 are p^F_t.
    """
    a = np.asarray(lin.A, dtype=float)
    nz, t_max = a.shape[0], horizon
    powers = [np.eye(nz)]
    for _ in range(t_max):
        powers.append(a @ powers[-1])
    g = np.zeros((2 * t_max, nz))
    h1 = np.zeros((2 * t_max, 4 * t_max))
    h2 = np.zeros((2 * t_max, 2 * t_max))
    for t in range(1, t_max + 1):
        rows = slice(2 * (t - 1), 2 * t)
        g[rows] = powers[t][:2]
        for s in range(t):
            m = powers[t - 1 - s][:2]
            h1[rows, 4 * s:4 * s + 4] = m @ lin.B1
            h2[rows, 2 * s:2 * s + 2] = m @ lin.B2
    return g, h1, h2


class LearnedPlanner(HorizonPlanner):
    """Guidance with a learned follower model; built once, ``plan`` per step."""

    def __init__(self, model: FollowerModel, world: World, leader: LeaderSpec,
                 solver: SolverSpec) -> None:
        self.model = model
        self.label = f"learned_{model.learner}"
        t = leader.horizon
        u = ca.SX.sym("u", 2 * t)
        xl0, q2 = ca.SX.sym("xl0", 4), ca.SX.sym("q_target", 2)
        part = LeaderHorizon(world, leader, xl0, u)
        lin = model.linear()
        self.linear = lin is not None
        if self.linear:
            self._free, h1, h2 = condense(lin, t)
            free = ca.SX.sym("g_z0", 2 * t)
            pf_all = free + ca.DM(h1) @ ca.vertcat(*part.states[:t]) + ca.DM(h2) @ u
            pf = [pf_all[2 * k:2 * k + 2] for k in range(t)]
        else:
            free = ca.SX.sym("z0", model.state_dim)
            z, pf = free, []
            for k in range(t):
                z = model.step_sym(z, part.states[k], part.control(k))
                pf.append(z[:2])
        rows = [part.rows(k) for k in range(1, t + 1)]
        lbx, ubx = part.control_bounds()
        nlp = HorizonNLP(
            x=u, p=ca.vertcat(xl0, q2, free), residuals=part.residuals(pf, q2),
            g=ca.vertcat(*(r[0] for r in rows)), lbx=lbx, ubx=ubx,
            lbg=np.concatenate([r[1] for r in rows]), ubg=np.concatenate([r[2] for r in rows]),
            horizon=t, x_widths=(2,), g_width=len(rows[0][1]))
        super().__init__(world, leader, solver, nlp)

    def parameters(self, xl: np.ndarray, xf: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        z0 = self.model.lift(xf[None])[0]
        return np.concatenate([xl, q_target, self._free @ z0 if self.linear else z0])

    def initial_guess(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        return np.zeros(2 * self.horizon)  # the leader stands still

    def predict_follower(self, xl_pred: np.ndarray, xf: np.ndarray,
                         x: np.ndarray) -> np.ndarray:
        ul = x[:2 * self.horizon].reshape(1, self.horizon, 2)
        pred = self.model.rollout(xf[None], xl_pred[None, :-1], ul)[0]
        return np.concatenate([xf[None], pred])
