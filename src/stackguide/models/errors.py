"""Held-out multi-step prediction errors, the measure comparable across learners.

For a horizon K, every window of K steps of every trajectory (starts s = 0..S-K) is predicted
open loop from the true x^F_s with the leader's true states and controls, and the K-th
prediction is compared with x^F_{s+K}: the position error ||p_hat - p|| (metres) and the
heading error |angle(d_hat) - angle(d)| (radians, wrapped to [0, pi]; d = (cos, sin) as
predicted, not necessarily a unit vector), each averaged over all windows.
"""

from __future__ import annotations

import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models.base import FollowerModel

HORIZONS = (1, 10, 30)


def windows(data: Interactions,
            horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All K-step windows: xf0 (M, 4), xl (M, K, 4), ul (M, K, 2), truth (M, K, 4), with
    M = N (S - K + 1), ordered by trajectory then start."""
    s = data.length
    starts = np.arange(s - horizon + 1)
    steps = starts[:, None] + np.arange(horizon)[None, :]  # (W, K)
    return (_flat(data.xf[:, starts]), _flat(data.xl[:, steps]), _flat(data.ul[:, steps]),
            _flat(data.xf[:, steps + 1]))


def _flat(a: np.ndarray) -> np.ndarray:
    """(N, W, ...) -> (N W, ...)."""
    return a.reshape(-1, *a.shape[2:])


def step_errors(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and heading (rad) errors of predicted states (..., 4) against the truth."""
    pos = np.linalg.norm(pred[..., :2] - truth[..., :2], axis=-1)
    cross = pred[..., 2] * truth[..., 3] - pred[..., 3] * truth[..., 2]
    dot = (pred[..., 2:] * truth[..., 2:]).sum(-1)
    return pos, np.abs(np.arctan2(cross, dot))


def rollout_errors(model: FollowerModel, data: Interactions,
                   horizons: tuple[int, ...] = HORIZONS) -> dict[str, float]:
    """{'err_pos_K', 'err_head_K'} for each horizon K <= S: mean K-step errors over windows."""
    out: dict[str, float] = {}
    for k in horizons:
        if k > data.length:
            continue
        xf0, xl, ul, truth = windows(data, k)
        pred = model.rollout(xf0, xl, ul)
        pos, head = step_errors(pred[:, -1], truth[:, -1])
        out[f"err_pos_{k}"], out[f"err_head_{k}"] = float(pos.mean()), float(head.mean())
    return out
