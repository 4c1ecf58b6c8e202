"""The report's number and list formatting, shared by its sections: significant digits, means
with their spread or interval, percentages, settings as the configs write them."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def num(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (no exponent for everyday magnitudes)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}g}" if abs(x) < 1e5 else f"{x:.2e}"


def mean_std(mean: float, std: float, digits: int = 3) -> str:
    """'mean (std)'; the mean alone when the std is NaN (one seed, ``analysis.spread``)."""
    return num(mean, digits) if math.isnan(std) else f"{num(mean, digits)} ({num(std, 2)})"


def mean_ci(mean: float, lo: float, hi: float) -> str:
    """'mean [lo, hi]'; the mean alone when the interval is NaN (one seed)."""
    return num(mean) if math.isnan(lo) else f"{num(mean)} [{num(lo)}, {num(hi)}]"


def ratio_interval(r: dict) -> str:
    """A ratio with its interval, ``r`` = {"ratio", "lo", "hi"}: "0.559 [0.501, 0.707]"."""
    return f"{num(r['ratio'])} [{num(r['lo'])}, {num(r['hi'])}]"


def pct(lo: float, hi: float) -> str:
    return f"[{100 * lo:.0f}%, {100 * hi:.0f}%]"


def percent(x: float) -> str:
    return "-" if x is None or math.isnan(x) else f"{100 * x:.0f}%"


def values(xs: Iterable[float]) -> str:
    """A list of settings as written in the configs: [0.7, 1.3]."""
    return "[" + ", ".join(f"{x:g}" for x in xs) + "]"


def seeds_text(seeds: Sequence[int]) -> str:
    """'seed 1', 'seeds 1 and 2'."""
    return f"seed{'s' if len(seeds) > 1 else ''} {words(seeds)}"


def diag(xs: Iterable[float]) -> str:
    """A diagonal weight as written in the text: diag(2, 1)."""
    return "diag(" + ", ".join(f"{x:g}" for x in xs) + ")"


def words(xs: Iterable[object]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    xs = [str(x) for x in xs]
    return " and ".join(xs) if len(xs) <= 2 else ", ".join(xs[:-1]) + " and " + xs[-1]
