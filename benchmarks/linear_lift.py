"""A linear lifted model of the Koopman model's size (nz = 14) for timing the planners before
the trained Koopman and EDMDc models exist: EDMDc with 10 fixed random Fourier features.

    z = [x; cos(W x + b)] (14,),  z' = A z + B1 x^L + B2 u^L  (one-step least squares)

It has the structure the planner exploits (linear in z, x^L, u^L; the lift only at z_0), so it
measures the condensed planner at nz = 14 honestly; it is not the study's EDMDc learner.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models.base import FitResult, FollowerModel, LinearLift, transitions


class RandomFeatureLift(FollowerModel):
    learner = "random_feature_lift"

    def __init__(self, config=None):
        super().__init__({"features": 10, "seed": 0, **(config or {})})
        k = int(self.config["features"])
        rng = np.random.default_rng(int(self.config["seed"]))
        self.w = rng.normal(size=(k, 4)) * np.array([0.3, 0.3, 1.0, 1.0])
        self.b = rng.uniform(0, 2 * np.pi, k)
        self.theta = np.zeros((4 + k, 4 + k + 6))

    @property
    def state_dim(self) -> int:
        return 4 + len(self.b)

    def lift(self, xf):
        xf = np.asarray(xf, dtype=float)
        return np.concatenate([xf, np.cos(xf @ self.w.T + self.b)], axis=-1)

    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log=None) -> FitResult:
        xf, xl, ul, xf_next = transitions(train)
        phi = np.concatenate([self.lift(xf), xl, ul], axis=1)
        sol, *_ = np.linalg.lstsq(phi, self.lift(xf_next), rcond=None)
        self.theta = sol.T
        return FitResult(self._loss(train), self._loss(test), 0.0)

    def _loss(self, data: Interactions) -> float:
        xf, xl, ul, xf_next = transitions(data)
        pred = self.step(self.lift(xf), xl, ul)[:, :4]
        return float(np.mean(np.sum((pred - xf_next) ** 2, axis=1)))

    def step(self, z, xl, ul):
        return np.concatenate([z, xl, ul], axis=-1) @ self.theta.T

    def step_sym(self, z, xl, ul):
        return ca.DM(self.theta) @ ca.vertcat(z, xl, ul)

    def linear(self) -> LinearLift:
        n = self.state_dim
        return LinearLift(self.theta[:, :n], self.theta[:, n:n + 4], self.theta[:, n + 4:])

    def tensors(self):
        return {"theta": self.theta, "w": self.w, "b": self.b}

    def expected_shapes(self):
        n = self.state_dim
        return {"theta": (n, n + 6), "w": (n - 4, 4), "b": (n - 4,)}

    def load_tensors(self, tensors):
        self.theta, self.w, self.b = tensors["theta"], tensors["w"], tensors["b"]
