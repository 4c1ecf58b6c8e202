"""DMD with control: x^F' = A x^F + B1 x^L + B2 u^L (4 x 10), gamma-discounted least squares.

The loss is sum_k gamma^k ||x^F_{k+1} - A x^F_k - B1 x^L_k - B2 u^L_k||^2, averaged over
trajectories, minimised in closed form (no SVD truncation, no bias), as in the paper's DMD.
It is the lifted model of ``stackguide.models.lifted`` with no observables beyond x^F.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models.base import FitResult, MetricLogger
from stackguide.models.config import DMDConfig, from_dict, to_dict
from stackguide.models.lifted import LiftedLinear


class DMD(LiftedLinear):
    learner = "dmd"

    def __init__(self, config: dict[str, Any]) -> None:
        self.cfg = from_dict(DMDConfig, config, self.learner)
        super().__init__(to_dict(self.cfg))
        self.theta = np.zeros((4, 10))  # [A B1 B2]

    @property
    def n_features(self) -> int:
        return 0

    def features(self, xf: np.ndarray) -> np.ndarray:
        return np.zeros((*np.shape(xf)[:-1], 0))

    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log: MetricLogger | None = None) -> FitResult:
        start = time.perf_counter()
        self.fit_theta(train, self.cfg.gamma)
        seconds = time.perf_counter() - start
        return FitResult(self.loss(train), self.loss(test), seconds,
                         extras=self.diagnostics(train, test))

    def loss(self, data: Interactions) -> float:
        """Mean over trajectories of the discounted squared one-step residuals."""
        return self.lifted_loss(data, self.cfg.gamma)

    def tensors(self) -> dict[str, np.ndarray]:
        return {"theta": self.theta}

    @classmethod
    def parameter_shapes(cls, config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        from_dict(DMDConfig, config, cls.learner)
        return {"theta": (4, 10)}

    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        self.theta = tensors["theta"]
