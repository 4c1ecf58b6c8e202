"""The spread over training seeds, one convention for every table, metric file and figure.

The spread of a metric over seeds is its sample standard deviation (ddof 1). With a single
seed it is NaN, never 0: one value carries no information about the spread (ddof 1 divides
by zero, and the t-interval of the mean has no degrees of freedom), whereas a 0 would read
as "the seeds agree exactly". Tables show the mean alone (no std or interval); CSV
and JSON files hold NaN.
"""

from __future__ import annotations

import numpy as np


def seed_std(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Sample std (ddof 1) of values over ``axis`` (the seeds); NaN with fewer than two."""
    values = np.asarray(values, dtype=float)
    if values.shape[axis] < 2:
        return np.full(np.delete(values.shape, axis), np.nan)
    return values.std(axis, ddof=1)
