"""The gradient-training loop shared by the torch learners (Koopman presets and the NN).

A learner hands over its trainable tensors, a loss over a batch of item indices, and an
evaluation of held-out metrics; this module runs the epochs (Adam, SGD with momentum or
L-BFGS; full batch or shuffled mini-batches drawn from a seeded numpy Generator), anneals the
learning rate (one L-BFGS epoch is one optimizer step of up to ``LBFGS_ITERATIONS``
iterations with a strong-Wolfe line search), streams curves to the logger and stops with
:class:`TrainingDiverged` on a non-finite or exploding loss.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from tqdm.auto import tqdm

from stackguide.models.base import MetricLogger
from stackguide.models.config import LBFGS_HISTORY, LBFGS_ITERATIONS, OptimConfig

if TYPE_CHECKING:
    import torch

LBFGS_BACKOFF = 10.0  # learning-rate divisor after a step that met a non-finite loss
log = logging.getLogger(__name__)


class TrainingDiverged(RuntimeError):
    """The training loss became NaN/inf or exploded; the message says where."""


@dataclass
class Curves:
    """Per-epoch training loss and the evaluations every ``eval_every`` epochs."""

    train_loss: list[float] = field(default_factory=list)
    evals: dict[str, list[float]] = field(default_factory=dict)
    eval_epochs: list[int] = field(default_factory=list)

    def as_dict(self) -> dict[str, list[float]]:
        return {"train_loss": self.train_loss, "eval_epoch": [float(e) for e in
                                                               self.eval_epochs], **self.evals}


def run(params: list[torch.Tensor], batch_loss: Callable[[torch.Tensor | None], torch.Tensor],
        n_items: int, cfg: OptimConfig, rng: np.random.Generator,
        evaluate: Callable[[], dict[str, float]], log: MetricLogger | None = None,
        progress: bool = True, desc: str = "train") -> Curves:
    """Minimise ``batch_loss`` over ``params`` (torch tensors with requires_grad).

    ``batch_loss(idx)`` returns the scalar loss (a torch tensor) of the items ``idx`` (a torch
    int64 tensor), or of all items when idx is None (full batch). ``evaluate()`` returns held-out
    metrics, called every ``cfg.eval_every`` epochs and after the last; each epoch's mean
    training loss and each evaluation go to ``log(metrics, epoch)``.
    """
    import torch

    opt = _optimizer(params, cfg)
    sched = None
    if cfg.schedule == "cosine":
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: _cosine(e, cfg))
    full = cfg.batch_size == 0 or cfg.batch_size >= n_items
    curves = Curves()
    best = math.inf
    bar = tqdm(range(cfg.epochs), desc=desc, disable=not progress, leave=False,
               mininterval=0.5)
    for epoch in bar:
        if full:
            total = _step(opt, lambda: batch_loss(None), cfg, epoch, desc)
        else:
            order = torch.as_tensor(rng.permutation(n_items))
            total = 0.0
            for start in range(0, n_items, cfg.batch_size):
                idx = order[start:start + cfg.batch_size]
                total += _step(opt, lambda idx=idx: batch_loss(idx), cfg, epoch, desc) * len(idx)
            total /= n_items
        if total > cfg.explode * best:
            raise TrainingDiverged(f"{desc}: loss exploded to {total:.3g} at epoch {epoch} "
                                   f"(best so far {best:.3g}); try a smaller learning rate")
        best = min(best, total)
        curves.train_loss.append(total)
        metrics = {"train_loss": total}
        if (epoch + 1) % cfg.eval_every == 0 or epoch == cfg.epochs - 1:
            with torch.no_grad():
                evals = evaluate()
            curves.eval_epochs.append(epoch)
            for k, v in evals.items():
                curves.evals.setdefault(k, []).append(v)
            metrics.update(evals)
            bar.set_postfix(loss=f"{total:.4g}", test=f"{evals.get('test_loss', math.nan):.4g}",
                            refresh=False)
        if log is not None:
            log(metrics, epoch)
        if sched is not None:
            sched.step()
    return curves


def _optimizer(params: list[torch.Tensor], cfg: OptimConfig) -> torch.optim.Optimizer:
    import torch

    if cfg.optimizer == "adam":
        return torch.optim.Adam(params, lr=cfg.lr)
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum)
    return torch.optim.LBFGS(params, lr=cfg.lr, max_iter=LBFGS_ITERATIONS,
                             history_size=LBFGS_HISTORY, line_search_fn="strong_wolfe")


def _cosine(epoch: int, cfg: OptimConfig) -> float:
    """Learning-rate factor: 1 at epoch 0, cfg.final_lr at the last epoch."""
    t = epoch / max(cfg.epochs - 1, 1)
    return cfg.final_lr + (1 - cfg.final_lr) * 0.5 * (1 + math.cos(math.pi * t))


class _TrialNotFinite(Exception):
    """An L-BFGS line-search trial point gave a non-finite loss."""


def _step(opt: torch.optim.Optimizer, loss_fn: Callable[[], torch.Tensor], cfg: OptimConfig,
          epoch: int, desc: str) -> float:
    """One optimiser step on loss_fn(); returns the loss before the step.

    A non-finite loss at the current parameters raises TrainingDiverged. For L-BFGS, a
    non-finite loss at a line-search trial point (torch's strong-Wolfe search cannot recover
    from one) undoes the whole step and divides the learning rate by ``LBFGS_BACKOFF``; the
    next epoch continues from the restored parameters.
    """
    seen: list[float] = []
    params = opt.param_groups[0]["params"]

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        value = float(loss.detach())
        if not math.isfinite(value):
            if seen:
                raise _TrialNotFinite
            raise TrainingDiverged(f"{desc}: loss is {value} at epoch {epoch}; training "
                                   "diverged (try a smaller learning rate)")
        seen.append(value)
        loss.backward()
        for p in params:  # L-BFGS flattens grads with view()
            if p.grad is not None and not p.grad.is_contiguous():
                p.grad = p.grad.contiguous()
        return loss

    if cfg.optimizer != "lbfgs":
        closure()
        opt.step()
        return seen[0]
    import torch

    snapshot = [p.detach().clone() for p in params]
    try:
        opt.step(closure)
    except _TrialNotFinite:
        with torch.no_grad():
            for p, saved in zip(params, snapshot, strict=True):
                p.copy_(saved)
        opt.state.clear()
        group = opt.param_groups[0]
        group["lr"] /= LBFGS_BACKOFF
        if group["lr"] < cfg.lr / LBFGS_BACKOFF**3:
            raise TrainingDiverged(f"{desc}: L-BFGS trial steps keep giving non-finite losses "
                                   f"at epoch {epoch} (lr now {group['lr']:.2g})") from None
        log.warning("%s: non-finite loss in the L-BFGS line search at epoch %d; step undone, "
                    "lr -> %.2g", desc, epoch, group["lr"])
    return seen[0]
