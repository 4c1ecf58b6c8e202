"""Statistics of the timing stage: planning times per step pooled over starts, and ratios of two
planners' pooled medians with a bootstrap interval over starts.

A planner's times are one array per start (its closed loop's steps), the starts the same for
every planner. Steps of one run are not independent (one machine state, one trajectory), so the
resampling unit is the start: a bootstrap sample draws starts with replacement and pools every
step of each drawn start, for both planners of a ratio alike (paired).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

PERCENTILE = 95  # the tail reported beside the median


def pooled(times: Sequence[np.ndarray]) -> dict[str, float | int]:
    """Median, p95 and max [ms] over every step of every start, the steps, and the tail ratio
    p95 / median; ``times``: per start, the per-step times [ms] (S arrays of (K_s,))."""
    steps = np.concatenate([np.asarray(t, dtype=float) for t in times])
    median, tail = float(np.median(steps)), float(np.percentile(steps, PERCENTILE))
    return {"median_ms": median, "p95_ms": tail, "max_ms": float(steps.max()),
            "steps": int(steps.size), "p95_over_median": tail / median}


def median_ratio(numerator: Sequence[np.ndarray], denominator: Sequence[np.ndarray],
                 resamples: int, seed: int, confidence: float = 0.95) -> dict[str, float]:
    """The ratio of two planners' pooled medians (per start, per-step times [ms], the same S
    starts in the same order) and its percentile bootstrap interval over starts (``resamples``
    draws of S starts with replacement, shared by both planners; scipy.stats.bootstrap)."""
    num = [np.asarray(t, dtype=float) for t in numerator]
    den = [np.asarray(t, dtype=float) for t in denominator]
    if len(num) != len(den) or not num:
        raise ValueError(f"a ratio needs the same starts on both sides ({len(num)} and "
                         f"{len(den)} given)")

    def ratio(idx: np.ndarray) -> float:
        idx = np.asarray(idx, dtype=int)
        return float(np.median(np.concatenate([num[i] for i in idx]))
                     / np.median(np.concatenate([den[i] for i in idx])))

    point = ratio(np.arange(len(num)))
    if len(num) == 1:  # one start: nothing to resample
        return {"ratio": point, "lo": point, "hi": point, "starts": 1}
    res = stats.bootstrap((np.arange(len(num)),), ratio, n_resamples=resamples,
                          vectorized=False, method="percentile", confidence_level=confidence,
                          random_state=np.random.default_rng(seed))
    lo, hi = res.confidence_interval
    return {"ratio": point, "lo": float(lo), "hi": float(hi), "starts": len(num)}
