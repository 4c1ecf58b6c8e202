"""One-step neural model: x^F' = f(x^F, x^L, u^L) by an MLP 10 -> hidden -> 4 (tanh or ReLU).

Trained on every transition of the training trajectories (the authors used only the first
transition of each) on the squared one-step error ||x^F' - f(.)||^2 in state units, averaged
over transitions. The net sees standardised inputs and predicts a standardised output:
f = base + out_mean + out_scale * net(.), base = x^F when ``residual`` (the net learns the
change of the state), else 0. Its model state is z = x^F; ``step_sym`` is the same MLP in
casadi, and ``linear()`` is None.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models import optim
from stackguide.models.base import FitResult, FollowerModel, MetricLogger, transitions
from stackguide.models.config import NNConfig, from_dict, to_dict
from stackguide.models.mlp import MLP, standardiser

if TYPE_CHECKING:
    import torch

    from stackguide.sim.backend import Sym


class NN(FollowerModel):
    learner = "nn"

    def __init__(self, config: dict[str, Any]) -> None:
        self.cfg = from_dict(NNConfig, config, self.learner)
        super().__init__(to_dict(self.cfg))
        self.sizes = [10, *self.cfg.hidden, 4]
        self.net = MLP.init(self.sizes, np.random.default_rng(0),  # replaced by fit or load
                            activation=self.cfg.activation)
        self.out_mean, self.out_scale = np.zeros(4), np.ones(4)

    @property
    def state_dim(self) -> int:
        return 4

    def lift(self, xf: np.ndarray) -> np.ndarray:
        return np.asarray(xf, dtype=float)

    def step(self, z: np.ndarray, xl: np.ndarray, ul: np.ndarray) -> np.ndarray:
        base = z if self.cfg.residual else 0.0
        return base + self.out_mean + self.out_scale * self.net(np.concatenate([z, xl, ul], -1))

    def step_sym(self, z: Sym, xl: Sym, ul: Sym) -> Sym:
        import casadi as ca

        out = ca.DM(self.out_mean) + ca.DM(self.out_scale) * self.net.sym(ca.vertcat(z, xl, ul))
        return z + out if self.cfg.residual else out

    # ------------------------------------------------------------------ training
    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log: MetricLogger | None = None) -> FitResult:
        import torch

        cfg = self.cfg
        start = time.perf_counter()
        rng = np.random.default_rng([seed, 2])
        xf, xl, ul, nxt = transitions(train)
        inputs = np.concatenate([xf, xl, ul], -1)
        target = nxt - xf if cfg.residual else nxt
        self.out_mean, self.out_scale = standardiser(target)
        mean, scale = standardiser(inputs) if cfg.standardize else (None, None)
        self.net = MLP.init(self.sizes, rng, mean, scale, cfg.activation)
        dtype = getattr(torch, cfg.dtype)
        params = self.net.torch_params(dtype)
        tr, te = self._tensors(train, dtype), self._tensors(test, dtype)

        def evaluate() -> dict[str, float]:
            return {"test_loss": float(self._loss(params, te, None))}

        curves = optim.run(params, lambda idx: self._loss(params, tr, idx), len(inputs),
                           cfg.optim, rng, evaluate, log, progress,
                           desc=self.label(train, seed))
        self.net.set_from_torch(params)
        seconds = time.perf_counter() - start
        with torch.no_grad():
            train_loss = float(self._loss(params, tr, None))
        return FitResult(train_loss, curves.evals["test_loss"][-1], seconds, curves.as_dict())

    def _tensors(self, data: Interactions, dtype: torch.dtype) -> dict:
        """Torch arrays of all transitions: inputs (M, 10), x^F (M, 4), x^F' (M, 4)."""
        import torch

        xf, xl, ul, nxt = transitions(data)
        return {"inp": torch.as_tensor(np.concatenate([xf, xl, ul], -1), dtype=dtype),
                "xf": torch.as_tensor(xf, dtype=dtype), "next": torch.as_tensor(nxt, dtype=dtype),
                "mean": torch.as_tensor(self.out_mean, dtype=dtype),
                "scale": torch.as_tensor(self.out_scale, dtype=dtype)}

    def _loss(self, params: list[torch.Tensor], t: dict,
              idx: torch.Tensor | None) -> torch.Tensor:
        """Mean over transitions of ||x^F' - f(x^F, x^L, u^L)||^2."""
        inp, xf, nxt = (t["inp"], t["xf"], t["next"]) if idx is None else (
            t["inp"][idx], t["xf"][idx], t["next"][idx])
        pred = t["mean"] + t["scale"] * self.net.torch_forward(params, inp)
        if self.cfg.residual:
            pred = pred + xf
        return ((pred - nxt) ** 2).sum(-1).mean()

    # ------------------------------------------------------------------ persistence
    def tensors(self) -> dict[str, np.ndarray]:
        return {"out_mean": self.out_mean, "out_scale": self.out_scale,
                **self.net.tensors("net")}

    @classmethod
    def parameter_shapes(cls, config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        sizes = [10, *from_dict(NNConfig, config, cls.learner).hidden, 4]
        return {"out_mean": (4,), "out_scale": (4,), **MLP.shapes(sizes, "net")}

    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        self.out_mean, self.out_scale = tensors["out_mean"], tensors["out_scale"]
        self.net = MLP.from_tensors(tensors, "net", len(self.sizes) - 1, self.cfg.activation)
