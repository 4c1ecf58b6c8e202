"""DMD with control: x^F' = A x^F + B1 x^L + B2 u^L (4 x 10), gamma-discounted least squares.

The loss is sum_k gamma^k ||x^F_{k+1} - A x^F_k - B1 x^L_k - B2 u^L_k||^2, averaged over
trajectories, minimised in closed form (no SVD truncation, no bias), as in the paper's DMD.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from stackguide.data import Interactions
from stackguide.models.base import FitResult, FollowerModel, LinearLift, discount_weights


class DMD(FollowerModel):
    learner = "dmd"

    def __init__(self, config):
        super().__init__({"gamma": 0.9, **config})
        self.theta = np.zeros((4, 10))  # [A B1 B2]

    @property
    def state_dim(self) -> int:
        return 4

    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log=None) -> FitResult:
        start = time.perf_counter()
        self.theta = discounted_least_squares(regressors(train), train.xf[:, 1:],
                                              float(self.config["gamma"]))
        seconds = time.perf_counter() - start
        return FitResult(self.loss(train), self.loss(test), seconds)

    def loss(self, data: Interactions) -> float:
        """Mean over trajectories of the discounted squared one-step residuals."""
        res = data.xf[:, 1:] - regressors(data) @ self.theta.T
        w = discount_weights(data.length, float(self.config["gamma"]))
        return float(np.mean((res**2).sum(-1) @ w))

    def lift(self, xf):
        return np.asarray(xf, dtype=float)

    def step(self, z, xl, ul):
        return np.concatenate([z, xl, ul], axis=-1) @ self.theta.T

    def step_sym(self, z, xl, ul):
        return ca.DM(self.theta) @ ca.vertcat(z, xl, ul)

    def linear(self) -> LinearLift:
        return LinearLift(self.theta[:, :4], self.theta[:, 4:8], self.theta[:, 8:])

    def tensors(self):
        return {"theta": self.theta}

    def expected_shapes(self):
        return {"theta": (4, 10)}

    def load_tensors(self, tensors):
        self.theta = tensors["theta"]


def regressors(data: Interactions) -> np.ndarray:
    """[x^F_k, x^L_k, u^L_k] for k = 0..S-1: (N, S, 10)."""
    return np.concatenate([data.xf[:, :-1], data.xl[:, :-1], data.ul], axis=-1)


def discounted_least_squares(phi: np.ndarray, target: np.ndarray, gamma: float) -> np.ndarray:
    """argmin_Theta sum_{i,k} gamma^k ||target[i,k] - Theta phi[i,k]||^2 for phi (N, S, p),
    target (N, S, q): Theta (q, p), solved by lstsq on sqrt-weighted rows."""
    w = np.sqrt(discount_weights(phi.shape[1], gamma))[None, :, None]
    a = (phi * w).reshape(-1, phi.shape[-1])
    b = (target * w).reshape(-1, target.shape[-1])
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    return sol.T
