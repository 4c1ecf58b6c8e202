"""EDMD with control: fixed observables h(x^F), Theta = [A B1 B2] by closed-form least squares.

y = [x^F; h(x^F)] with h either random Fourier features sqrt(2/D) cos(W s + b) (W ~ N(0,
1/bandwidth^2), b ~ U[0, 2 pi)) or Gaussian RBFs at D training states, both of the
standardised state s = (x^F - mean) / scale; the features are drawn once from the seed and
saved with the model. Theta minimises the paper's gamma-discounted lifted one-step loss
(ridge-regularised), the classic Koopman baseline the paper does not run.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models.base import FitResult, MetricLogger
from stackguide.models.config import EDMDcConfig, from_dict, to_dict
from stackguide.models.lifted import N_INPUTS, LiftedLinear
from stackguide.models.mlp import standardiser


class EDMDc(LiftedLinear):
    learner = "edmdc"

    def __init__(self, config: dict[str, Any]) -> None:
        self.cfg = from_dict(EDMDcConfig, config, self.learner)
        super().__init__(to_dict(self.cfg))
        d = self.cfg.n_features
        self.mean, self.scale = np.zeros(4), np.ones(4)
        self.centres = np.zeros((d, 4))  # rff: frequencies W; rbf: centres
        self.phase = np.zeros(d)  # rff only (kept zero for rbf)
        self.theta = np.zeros((4 + d, 4 + d + N_INPUTS))

    @property
    def n_features(self) -> int:
        return self.cfg.n_features

    def features(self, xf: np.ndarray) -> np.ndarray:
        s = (np.asarray(xf, dtype=float) - self.mean) / self.scale
        if self.cfg.features == "rff":
            return np.sqrt(2.0 / self.n_features) * np.cos(s @ self.centres.T + self.phase)
        sq = (s**2).sum(-1, keepdims=True) - 2 * s @ self.centres.T + (self.centres**2).sum(-1)
        return np.exp(-np.maximum(sq, 0.0) / (2 * self.cfg.bandwidth**2))

    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log: MetricLogger | None = None) -> FitResult:
        cfg = self.cfg
        start = time.perf_counter()
        rng = np.random.default_rng([seed, 3])
        self.mean, self.scale = standardiser(train.xf)
        d = cfg.n_features
        if cfg.features == "rff":
            self.centres = rng.normal(0.0, 1.0 / cfg.bandwidth, (d, 4))
            self.phase = rng.uniform(0.0, 2 * np.pi, d)
        else:
            states = train.xf.reshape(-1, 4)
            self.centres = (states[rng.choice(len(states), d, replace=False)] - self.mean
                            ) / self.scale
            self.phase = np.zeros(d)
        y = self.fit_theta(train, cfg.gamma, cfg.ridge)
        seconds = time.perf_counter() - start
        return FitResult(self.lifted_loss(train, cfg.gamma, y=y),
                         self.lifted_loss(test, cfg.gamma), seconds,
                         extras=self.diagnostics(train, test))

    def tensors(self) -> dict[str, np.ndarray]:
        return {"theta": self.theta, "mean": self.mean, "scale": self.scale,
                "centres": self.centres, "phase": self.phase}

    @classmethod
    def parameter_shapes(cls, config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        d = from_dict(EDMDcConfig, config, cls.learner).n_features
        return {"theta": (4 + d, 4 + d + N_INPUTS), "mean": (4,), "scale": (4,),
                "centres": (d, 4), "phase": (d,)}

    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        for name in ("theta", "mean", "scale", "centres", "phase"):
            setattr(self, name, tensors[name])
