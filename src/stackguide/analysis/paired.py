"""What a follower model buys: every planner of a study against the no-model baseline, paired
over the same start pairs.

A study's ``results.csv`` has one row per closed-loop run (planner, model seed, condition,
start index). Two planners' runs from the same start index of the same condition saw the same
start pair, so their outcomes pair up. A run that ``reached`` had no collision and no
separation breach on the way (either ends it), so reached is reached AND safe.

Per planner, over the starts both ran:

- reached by each, and the discordant pairs: ``gained`` (the planner reached, the baseline did
  not) and ``lost`` (the reverse). ``p_value`` is the exact two-sided sign test (McNemar's exact
  test) on them: the chance of a split at least this uneven if either were equally likely to
  win a discordant pair;
- over the starts both reached: the median steps of each and the median of the paired
  differences (baseline minus planner: steps saved), the same for the leader's control cost;
- over all its runs: how many ended unsafe (a collision of either robot, or a separation
  breach), the least swept clearance of the follower (m, to an obstacle's body) and the least
  separation (m, centre to centre).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.stats import binomtest

BASELINE = "no_model"
UNSAFE_REASONS = ("collision_leader", "collision_follower", "separation")
KEYS = ["condition", "start"]


def main_runs(results: pd.DataFrame, model_seed: int) -> pd.DataFrame:
    """The runs of each planner's main model: learned planners' ``model_seed``, and every run of
    the planners without a model seed (-1)."""
    return results[results.model_seed.isin([model_seed, -1])]


def _median(values: pd.Series) -> float:
    return float(values.median()) if len(values) else math.nan


def paired_rows(results: pd.DataFrame, model_seed: int,
                baseline: str = BASELINE) -> list[dict]:
    """One dict per planner other than ``baseline`` (in the order they first appear), with
    the fields of the module docstring; [] when the study has no ``baseline`` runs."""
    runs = main_runs(results, model_seed)
    base = runs[runs.planner == baseline].set_index(KEYS)
    if base.empty:
        return []
    rows = []
    for planner in dict.fromkeys(runs.planner):
        if planner == baseline:
            continue
        own = runs[runs.planner == planner].set_index(KEYS)
        both = own.join(base, how="inner", suffixes=("", "_base"))
        won, base_won = both.success.astype(bool), both.success_base.astype(bool)
        gained, lost = int((won & ~base_won).sum()), int((~won & base_won).sum())
        p = binomtest(gained, gained + lost).pvalue if gained + lost else 1.0
        reached = both[won & base_won]
        rows.append({
            "planner": planner,
            "runs": len(both),
            "reached": int(won.sum()),
            "reached_baseline": int(base_won.sum()),
            "gained": gained,
            "lost": lost,
            "p_value": float(p),
            "both_reached": len(reached),
            "median_steps": _median(reached.steps),
            "median_steps_baseline": _median(reached.steps_base),
            "median_steps_saved": _median(reached.steps_base - reached.steps),
            "median_cost": _median(reached.control_cost),
            "median_cost_baseline": _median(reached.control_cost_base),
            "median_cost_saved": _median(reached.control_cost_base - reached.control_cost),
            "unsafe_ends": int(both.reason.isin(UNSAFE_REASONS).sum()),
            "unsafe_ends_baseline": int(both.reason_base.isin(UNSAFE_REASONS).sum()),
            "min_swept_clearance_follower": float(np.nanmin(both.min_swept_clearance_follower)),
            "min_separation": float(np.nanmin(both.min_separation)),
            "min_separation_baseline": float(np.nanmin(both.min_separation_base)),
        })
    return rows


def verdict(row: dict, alpha: float = 0.05) -> str:
    """One phrase on what the planner's model buys over the baseline in reaching: ``more
    reached`` / ``fewer reached`` when the sign test rejects a tie at ``alpha``, else ``no
    difference in reaching``."""
    if row["p_value"] < alpha:
        return "more reached" if row["gained"] > row["lost"] else "fewer reached"
    return "no difference in reaching"
