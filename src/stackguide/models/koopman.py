"""Deep Koopman learners: y = [x^F; h(x^F)], y' = A y + B1 x^L + B2 u^L, x^F = y[:4].

h is an MLP 4 -> hidden -> lift_dim (ReLU). Two presets share this code (their configs are
``conf/learner/koopman.yaml`` and ``koopman_paper.yaml``):

* ``koopman`` (our default): standardised input to h, A and B initialised by least squares on
  the lifted one-step residual given the initial h, then full-batch L-BFGS on the state-space
  rollout loss from windows starting at s = 0, 10, 20 (see ``KoopmanConfig``), evaluated
  exactly from second moments (``rollout_loss_from_moments``). That loss is measured on x^F
  only, so shrinking h cannot lower it: the embedding-collapse failure of the lifted loss has
  no pull here.
* ``koopman_paper``: the authors' protocol, the lifted loss with every y_k from the true state,
  A and B from U[0, 1), SGD lr 1e-4 momentum 0.6, batch 64 trajectories, 1000 epochs. It is
  vectorised: one forward pass of h over all S+1 states of a batch.

Both report the collapse measures ``h_scale`` and ``h_nonaffine`` and the paper's lifted loss
(gamma 0.9), which is what the paper's Table 1 lists (see ``LiftedLinear.diagnostics``).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models import optim
from stackguide.models.base import FitResult, MetricLogger
from stackguide.models.config import KoopmanConfig, from_dict, to_dict
from stackguide.models.lifted import N_INPUTS, LiftedLinear
from stackguide.models.mlp import MLP, standardiser

if TYPE_CHECKING:
    import torch


class Koopman(LiftedLinear):
    learner = "koopman"

    def __init__(self, config: dict[str, Any]) -> None:
        self.cfg = from_dict(KoopmanConfig, config, self.learner)
        super().__init__(to_dict(self.cfg))
        self.sizes = [4, *self.cfg.hidden, self.cfg.lift_dim]
        self.h = MLP.init(self.sizes, np.random.default_rng(0))  # replaced by fit or load
        nz = self.state_dim
        self.theta = np.zeros((nz, nz + N_INPUTS))

    # ------------------------------------------------------------------ observables
    @property
    def n_features(self) -> int:
        return self.cfg.lift_dim

    def features(self, xf: np.ndarray) -> np.ndarray:
        return self.h(xf)

    # ------------------------------------------------------------------ training
    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log: MetricLogger | None = None) -> FitResult:
        import torch

        cfg = self.cfg
        start = time.perf_counter()
        rng = np.random.default_rng([seed, 1])
        mean, scale = standardiser(train.xf) if cfg.standardize else (None, None)
        self.h = MLP.init(self.sizes, rng, mean, scale)
        nz = self.state_dim
        if cfg.init == "lstsq":
            self.fit_theta(train, cfg.gamma)
        else:
            self.theta = rng.uniform(0.0, 1.0, (nz, nz + N_INPUTS))
        dtype = getattr(torch, cfg.dtype)
        params = [*self.h.torch_params(dtype), torch.tensor(self.theta, dtype=dtype,
                                                            requires_grad=True)]
        loss_of = self._rollout_loss if cfg.loss == "rollout" else self._lifted_loss
        tr, te = self._tensors(train, dtype), self._tensors(test, dtype)

        def evaluate() -> dict[str, float]:
            return {"test_loss": float(loss_of(params, te, None)),
                    "h_scale": float(self._h_rms(params, tr))}

        curves = optim.run(params, lambda idx: loss_of(params, tr, idx), train.n, cfg.optim,
                           rng, evaluate, log, progress, desc=self.label(train, seed))
        self.h.set_from_torch(params[:-1])
        self.theta = params[-1].detach().double().numpy()
        seconds = time.perf_counter() - start
        final = [p.detach().double() for p in params]  # the reported losses in float64
        with torch.no_grad():
            train_loss, test_loss = (float(loss_of(final, self._tensors(d, torch.float64),
                                                   None)) for d in (train, test))
        return FitResult(train_loss, test_loss, seconds, curves.as_dict(),
                         self.diagnostics(train, test))

    def _tensors(self, data: Interactions, dtype: torch.dtype) -> dict:
        """Torch views of one data set.

        Lifted loss: states xf (N, S+1, 4) and inputs w = [x^L, u^L] (N, S, 6). Rollout loss:
        windows start at s = 0, stride, 2 stride, ... < S and run min(horizon, S - s) steps;
        windows of equal length L form a group holding the start states x0 (N, W, 4),
        inputs (N, W, 6L) and targets (N, W, 4L), step-major, in ``dtype``, and their
        data-only moments in float64.
        """
        import torch

        w = np.concatenate([data.xl[:, :-1], data.ul], -1)
        t = {"xf": torch.as_tensor(data.xf, dtype=dtype)}
        if self.cfg.loss == "lifted":
            t.update(w=torch.as_tensor(w, dtype=dtype),
                     discount=torch.as_tensor(self.cfg.gamma ** np.arange(data.length),
                                              dtype=dtype))
            return t
        starts = np.arange(0, data.length, self.cfg.stride)
        lengths = np.minimum(self.cfg.horizon, data.length - starts)
        t["groups"] = []
        for hor in np.unique(lengths)[::-1]:
            first = starts[lengths == hor]
            steps = first[:, None] + np.arange(hor)[None, :]  # (W, L)
            n, nw = data.n, len(first)
            win_w = torch.as_tensor(w[:, steps].reshape(n, nw, hor * N_INPUTS))
            win_x = torch.as_tensor(data.xf[:, steps + 1].reshape(n, nw, hor * 4))
            t["groups"].append({
                "x0": torch.as_tensor(data.xf[:, first], dtype=dtype),
                "win_w": win_w.to(dtype), "win_x": win_x.to(dtype),
                "const": _window_constants(win_w, win_x),
                "discount": torch.as_tensor(self.cfg.gamma ** np.arange(hor))})
        return t

    def _lift_t(self, params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        import torch

        return torch.cat([x, self.h.torch_forward(params[:-1], x)], dim=-1)

    def _h_rms(self, params: list[torch.Tensor], t: dict) -> float:
        h = self.h.torch_forward(params[:-1], t["xf"])
        return float((h**2).mean().sqrt())

    def _lifted_loss(self, params: list[torch.Tensor], t: dict,
                     idx: torch.Tensor | None) -> torch.Tensor:
        """mean_i sum_k gamma^k ||y_{k+1} - Theta [y_k; w_k]||^2 (/ nz with coord_mean), y
        from the true states."""
        import torch

        xf, w = (t["xf"], t["w"]) if idx is None else (t["xf"][idx], t["w"][idx])
        y = self._lift_t(params, xf)  # (B, S+1, nz): one pass over all states
        res = y[:, 1:] - torch.cat([y[:, :-1], w], -1) @ params[-1].T
        sq = (res**2).mean(-1) if self.cfg.coord_mean else (res**2).sum(-1)
        return (sq @ t["discount"]).mean()

    def _rollout_loss(self, params: list[torch.Tensor], t: dict,
                      idx: torch.Tensor | None) -> torch.Tensor:
        """Mean over windows of sum_{k=1}^L gamma^(k-1) ||x^F_{s+k} - C y_k||^2, where y runs
        open loop from y_0 = g(x^F_s): computed exactly from second moments, not by rolling
        out every window (see ``rollout_loss_from_moments``)."""
        total, count = 0.0, 0
        for g in t["groups"]:
            if idx is None:
                x0, win_w, win_x, const = g["x0"], g["win_w"], g["win_x"], g["const"]
            else:
                x0, win_w, win_x = g["x0"][idx], g["win_w"][idx], g["win_x"][idx]
                const = _window_constants(win_w.double(), win_x.double())
            y0 = self._lift_t(params, x0.reshape(-1, 4))  # (M, nz)
            loss = rollout_loss_from_moments(params[-1].double(), y0,
                                             win_w.reshape(len(y0), -1),
                                             win_x.reshape(len(y0), -1), const, g["discount"])
            total, count = total + loss * len(y0), count + len(y0)
        return total / count

    # ------------------------------------------------------------------ persistence
    def tensors(self) -> dict[str, np.ndarray]:
        return {"theta": self.theta, **self.h.tensors("h")}

    @classmethod
    def parameter_shapes(cls, config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        cfg = from_dict(KoopmanConfig, config, cls.learner)
        nz = 4 + cfg.lift_dim  # the state dimension: x^F and its lift
        return {"theta": (nz, nz + N_INPUTS), **MLP.shapes([4, *cfg.hidden, cfg.lift_dim], "h")}

    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        self.theta = tensors["theta"]
        self.h = MLP.from_tensors(tensors, "h", len(self.sizes) - 1)


class KoopmanPaper(Koopman):
    """The authors' training protocol (its defaults live in conf/learner/koopman_paper.yaml)."""

    learner = "koopman_paper"


def _window_constants(win_w: torch.Tensor, win_x: torch.Tensor) -> dict:
    """Data-only second moments of windows: inputs (..., 6H), targets (..., 4H) ->
    Sww (6H, 6H), Sxw (4H, 6H), sxx (H,) = sum ||x_k||^2, and the window count m."""
    ww, xx = win_w.reshape(-1, win_w.shape[-1]), win_x.reshape(-1, win_x.shape[-1])
    return {"Sww": ww.T @ ww, "Sxw": xx.T @ ww, "sxx": (xx**2).reshape(len(xx), -1, 4).sum(
        (0, 2)), "m": len(xx)}


def rollout_loss_from_moments(theta: torch.Tensor, y0: torch.Tensor, win_w: torch.Tensor,
                              win_x: torch.Tensor, const: dict,
                              discount: torch.Tensor) -> torch.Tensor:
    """The open-loop rollout loss of y' = A y + B w, x = y[:4], from second moments.

    theta (nz, nz+6) = [A B] (float64); y0 (M, nz) the lifted window starts; win_w (M, 6H)
    the inputs w_0..w_{H-1}; win_x (M, 4H) the targets x_1..x_H; ``const`` their data-only
    moments (float64); discount (H,). The moments of y0 are summed in y0's dtype (float32
    is 3.5x faster here; relative error ~3e-7) and the quadratic form is float64. The
    prediction of step k is linear in phi = [y0; w_0; ...; w_{H-1}]:
    x_hat_k = P_k phi with P_k = [C A^k, C A^{k-1} B, ..., C B, 0, ..., 0], so

        sum_m ||x_k - P_k phi||^2 = sum_m ||x_k||^2 - 2 tr(P_k S_phi,x_k) + tr(P_k G P_k^T)

    with the Gram matrix G = sum_m phi phi^T. Only the moments that involve y0 depend on h,
    so one iteration costs O(M nz 10H) for them plus O((nz + 6H)^2 4H) for the quadratic
    form, instead of H sequential steps over all M windows and their backward pass.
    Returns mean over windows of sum_k discount[k-1] ||x_k - x_hat_k||^2 (float64 scalar).
    """
    import torch

    nz = theta.shape[0]
    a, b = theta[:, :nz], theta[:, nz:]
    hor = len(discount)
    # C A^k for k = 0..H (C = [I 0]) and the Markov parameters F_i = C A^i B, i = 0..H-1
    ca = [a[:4]]
    for _ in range(hor - 1):
        ca.append(ca[-1] @ a)
    ca_k = torch.stack(ca)  # (H, 4, nz): C A^k for k = 1..H
    markov = torch.cat([torch.eye(4, nz, dtype=theta.dtype)[None], ca_k[:-1]]) @ b  # (H, 4, 6)
    # block (k, j) of the input part is F_{k-1-j} for j < k, else 0 (index H: a zero block)
    k_idx, j_idx = np.meshgrid(np.arange(1, hor + 1), np.arange(hor), indexing="ij")
    toeplitz = torch.as_tensor(np.where(j_idx < k_idx, k_idx - 1 - j_idx, hor))
    padded = torch.cat([markov, torch.zeros(1, 4, N_INPUTS, dtype=theta.dtype)])
    p_w = padded[toeplitz].permute(0, 2, 1, 3).reshape(4 * hor, N_INPUTS * hor)
    p = torch.cat([ca_k.reshape(4 * hor, nz), p_w], 1)  # (4H, nz + 6H)
    syy, syw, sxy = (s.double() for s in (y0.T @ y0, y0.T @ win_w, win_x.T @ y0))
    gram = torch.cat([torch.cat([syy, syw], 1), torch.cat([syw.T, const["Sww"]], 1)], 0)
    s_xphi = torch.cat([sxy, const["Sxw"]], 1)  # (4H, nz + 6H)
    cross = (p * s_xphi).sum(1).reshape(hor, 4).sum(1)
    quad = ((p @ gram) * p).sum(1).reshape(hor, 4).sum(1)
    return discount @ (const["sxx"] - 2 * cross + quad) / const["m"]
