"""A one-step ReLU network of the paper's NN size (10-30-30-4 on [x^F, x^L, u^L]) for timing the
NN planner before the trained NN exists: DMD plus a small random residual network.

    x^F' = DMD(x^F, x^L, u^L) + W3 relu(W2 relu(W1 [x^F; x^L; u^L] + b1) + b2)

The weights are random (seeded) and small, so closed-loop runs stay in range; the point is the
planner's cost with a nonlinear, non-smooth model of this size, not its predictions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stackguide.models.base import FollowerModel


class MLPStandIn(FollowerModel):
    learner = "mlp_standin"

    def __init__(self, base: FollowerModel, seed: int = 0):
        super().__init__({"seed": seed})
        rng = np.random.default_rng(seed)
        self.base = base
        self.w1, self.b1 = 0.1 * rng.normal(size=(30, 10)), np.zeros(30)
        self.w2, self.b2 = 0.1 * rng.normal(size=(30, 30)), np.zeros(30)
        self.w3 = 0.01 * rng.normal(size=(4, 30))

    @property
    def state_dim(self) -> int:
        return 4

    def fit(self, train, test, seed, progress=True, log=None):
        return self.base.fit(train, test, seed, progress, log)

    def lift(self, xf):
        return np.asarray(xf, dtype=float)

    def step(self, z, xl, ul):
        h = np.concatenate([z, xl, ul], axis=-1)
        a = np.maximum(np.maximum(h @ self.w1.T + self.b1, 0) @ self.w2.T + self.b2, 0)
        return self.base.step(z, xl, ul) + a @ self.w3.T

    def step_sym(self, z, xl, ul):
        h = ca.vertcat(z, xl, ul)
        a = ca.fmax(ca.DM(self.w2) @ ca.fmax(ca.DM(self.w1) @ h + self.b1, 0) + self.b2, 0)
        return self.base.step_sym(z, xl, ul) + ca.DM(self.w3) @ a

    def tensors(self):
        return {"w1": self.w1, "b1": self.b1, "w2": self.w2, "b2": self.b2, "w3": self.w3}

    def expected_shapes(self):
        return {k: v.shape for k, v in self.tensors().items()}

    def load_tensors(self, tensors):
        for k, v in tensors.items():
            setattr(self, k, v)
