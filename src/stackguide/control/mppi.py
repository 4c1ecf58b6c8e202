"""The MPPI peer of the lead planner (``leader=mppi``): model predictive path integral control
from ``pytorch-mppi`` (Williams et al. 2017, the maintained library), on the lead planner's
prediction, score and safety checks, so that the two differ in their search alone.

Each step, ``pytorch_mppi.MPPI`` samples K control sequences (H, 2) around its nominal one
(Gaussian noise of standard deviations ``noise_v``, ``noise_w``; bounds v in [0, v_max],
w in [-w_max, w_max]), has them scored, weights them by exp(-cost / lambda) and moves the
nominal to their weighted mean (the library's update, with its perturbation cost), shifting it
by one step between calls. The scoring is the lead planner's own
(``LeadPlanner.evaluate_controls``: the planner's follower model, the obstacle clamp of learned
predictions, her speed capped by her free run, the score J = path_weight sum_t D(p^F_t) +
terminal_weight D(p^F_H) + cut_weight sum_t c_t, and the continuous-time safety checks with the
model's conformal radii), handed to the library as its terminal cost over the whole sampled
trajectories; its per-step dynamics are the identity (the lead rollout runs in numpy, not in
torch). An unsafe sequence costs ``UNSAFE_COST`` plus its worst step's shortfall (m), an invalid one
``INVALID_COST``: finite, so the weights stay defined when few samples are safe.

The step she applies is judged as the lead planner judges its candidates: the updated nominal
if it is safe; else the best safe sample of this step (which becomes the nominal); else the
least unsafe sample (the safest first step, then the safest rollout), status ``unsafe``.

The library draws its noise from torch's global generator; each plan runs on a generator state
of its own (``reset`` seeds it with ``seed``), so runs are reproducible and no other torch user
sees its draws.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from pytorch_mppi import MPPI

from stackguide.control.lead import UNSAFE, LeadPlanner, Rollouts
from stackguide.control.ocp import Plan
from stackguide.control.problem import MppiSpec

UNSAFE_COST = 100.0  # m of score: above any safe sequence's (at most ~ (H + 1) x the box side)
INVALID_COST = 1000.0  # her state left the free space


class MppiPlanner:
    """MPPI over her control sequences, judged by a ``LeadPlanner`` (``evaluator``: its model,
    score and safety checks); ``plan(xl, xf) -> Plan`` like the others. Times are the whole
    ``plan`` call."""

    label = "mppi"

    def __init__(self, evaluator: LeadPlanner, spec: MppiSpec) -> None:
        world = evaluator.world
        self.evaluator, self.spec = evaluator, spec
        self._context: tuple[np.ndarray, np.ndarray] | None = None
        self._last: Rollouts | None = None
        sigma = torch.diag(torch.tensor([spec.noise_v ** 2, spec.noise_w ** 2],
                                        dtype=torch.float64))
        self.mppi = MPPI(self._identity, self._no_running_cost, nx=1, noise_sigma=sigma,
                         num_samples=spec.samples, horizon=evaluator.horizon,
                         terminal_state_cost=self._cost, lambda_=spec.temperature,
                         u_min=torch.tensor([0.0, -world.w_max], dtype=torch.float64),
                         u_max=torch.tensor([world.v_max, world.w_max], dtype=torch.float64),
                         u_init=torch.zeros(2, dtype=torch.float64),
                         U_init=torch.zeros(evaluator.horizon, 2, dtype=torch.float64))
        self._state = torch.zeros(1, dtype=torch.float64)
        self.reset()

    @property
    def horizon(self) -> int:
        return self.evaluator.horizon

    def reset(self) -> None:
        """A still nominal (v = w = 0 throughout) and the noise's generator seeded again."""
        self.mppi.U = torch.zeros(self.horizon, 2, dtype=torch.float64)
        self._rng = torch.Generator().manual_seed(self.spec.seed).get_state()

    @staticmethod
    def _identity(state: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return state

    @staticmethod
    def _no_running_cost(state: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return torch.zeros(len(state), dtype=torch.float64)

    def _cost(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The library's terminal cost of its K sampled sequences actions (1, K, H, 2): the
        lead score, or the unsafe and invalid costs (K,)."""
        xl, xf = self._context
        result = self.evaluator.evaluate_controls(xl, xf, actions[0].numpy())
        self._last = result
        cost = np.where(np.isfinite(result.score), result.score,
                        UNSAFE_COST + np.minimum(-result.slack, UNSAFE_COST))
        cost[np.isneginf(result.slack)] = INVALID_COST
        return torch.from_numpy(cost)

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        """Her controls (H, 2) from the leader's xl (4,) and the follower's xf (4,)."""
        start = time.perf_counter()
        xl, xf = np.asarray(xl, dtype=float), np.asarray(xf, dtype=float)
        self._context = (xl, xf)
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self._rng)
            self.mppi.command(self._state)
            self._rng = torch.get_rng_state()
        samples = self._last
        nominal = self.evaluator.evaluate_controls(xl, xf, self.mppi.U.numpy()[None])
        if np.isfinite(nominal.score[0]):
            result, k, status = nominal, 0, "ok"
        elif np.isfinite(samples.score).any():
            k = int(np.argmin(samples.score))
            result, status = samples, "ok"
            self.mppi.U = torch.from_numpy(samples.ul[k].copy())
        else:
            result = samples.extend(nominal)
            k = result.least_unsafe()
            status = UNSAFE if np.isfinite(result.slack[k]) else "no_valid_candidate"
        seconds = time.perf_counter() - start
        xl_pred, xf_pred = result.xl[k], result.xf[k]
        return Plan(result.ul[k], status != "no_valid_candidate", status, self.spec.samples,
                    seconds, predict=lambda: (xl_pred, xf_pred))
