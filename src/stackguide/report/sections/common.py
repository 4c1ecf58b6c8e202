"""Helpers of several sections: the settings the guide runs and studies carry, rates and tables."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pandas as pd

from stackguide.report.document import Table
from stackguide.report.formatting import num, pct, percent, values


# ---------------------------------------------------------------------------- settings
def guide_setting(runs: dict, *keys: str) -> Any:
    """The setting at ``keys`` (e.g. "guidance", "max_steps") shared by every run of one
    leader problem (``Inputs.guide[leader]``); ValueError if the runs disagree."""
    found = []
    for v in runs.values():
        x = v["settings"]
        for k in keys:
            x = x[k]
        found.append(x)
    if any(x != found[0] for x in found):
        raise ValueError(f"the guide runs disagree on {'.'.join(keys)}: {found}")
    return found[0]


_MODEL_PATH = re.compile(r"n(\d+)[/\\]s(\d+)[/\\]?$")


def model_label(runs: dict) -> str:
    """Which models the learned planners of one leader problem used, from their settings'
    model.path (``.../n<N>/s<seed>``): 'the seed-0 models at N = 10000'."""
    found = set()
    for v in runs.values():
        path = v["settings"].get("model", {}).get("path")
        if path:
            m = _MODEL_PATH.search(path)
            found.add((int(m.group(1)), int(m.group(2))) if m else path)
    if len(found) == 1 and isinstance(next(iter(found)), tuple):
        n, seed = next(iter(found))
        return f"the seed-{seed} models at N = {n}"
    return "the models " + ", ".join(f"`{f}`" for f in sorted(map(str, found)))


def main_rows(df: pd.DataFrame, settings: dict, condition: str | None = None) -> pd.DataFrame:
    """The rows (results or summary cells) of a study's ``condition`` (default: its first)
    with its main model seed (models.seed) or none (-1: the model-based planner)."""
    condition = settings["conditions"][0]["name"] if condition is None else condition
    seed = settings["models"]["seed"]
    return df[(df.condition == condition) & df.model_seed.isin([seed, -1])]


def starts_text(starts: dict) -> str:
    """How a study's start pairs were drawn, from its starts settings."""
    if starts["kind"] == "paper_like":
        lo, hi = starts["leader_distance"]
        leader = (f"the leader {lo:g} to {hi:g} from the follower, her heading within "
                  f"{starts['heading_offset_deg']:g} degrees of her bearing to the destination")
    else:
        leader = (f"the leader within {starts['leader_radius']:g} of the follower, both "
                  "headings uniform")
    return (f"{starts['count']} random valid start pairs ({leader}; the follower at least "
            f"{starts['min_goal_distance']:g} from the destination)")


def conditions_text(conditions: list[dict]) -> str:
    """What each condition of a study does to the true follower, from its settings."""
    parts = []
    for c in conditions:
        if c.get("alone"):
            what = "the follower alone, the leader standing still"
        elif c["weight_range"]:
            what = (f"his weights Q1, Q2, Q3, R each scaled by a factor drawn uniformly in "
                    f"{values(c['weight_range'])} per start")
        elif c["noise"] > 0:
            what = f"his position observed with Gaussian noise of std {c['noise']:g}"
        else:
            what = "the nominal follower"
        parts.append(f"`{c['name']}`: {what}")
    return "; ".join(parts)


# ---------------------------------------------------------------------------- measures
def max_heading_change(xf: np.ndarray) -> float:
    """The largest heading change [rad] of any run from its start, xf (runs, K+1, 4) padded
    with NaN."""
    th = np.arctan2(xf[..., 3], xf[..., 2])
    change = np.abs((th - th[:, :1] + np.pi) % (2 * np.pi) - np.pi)
    return float(np.nanmax(change)) if np.isfinite(change).any() else 0.0


# ---------------------------------------------------------------------------- rates
def rate(r: dict) -> dict:
    """successes, runs, rate and its Wilson 95% interval of a summary cell (a mapping)."""
    return {"successes": int(r["successes"]), "runs": int(r["runs"]),
            "rate": float(r["success_rate"]), "lo": float(r["success_lo"]),
            "hi": float(r["success_hi"])}


def rate_cell(r: dict) -> str:
    return (f"{int(r['successes'])}/{int(r['runs'])} ({percent(r['success_rate'])}) "
            f"{pct(r['success_lo'], r['success_hi'])}")


def rate_range(rates: list[float]) -> str:
    """The lowest to the highest of some success rates, in percent ('-' without any)."""
    if not rates:
        return "-"
    lo, hi = min(rates), max(rates)
    return percent(lo) if percent(lo) == percent(hi) else f"{percent(lo)}-{percent(hi)}"


def records(df: pd.DataFrame) -> list[dict]:
    """A frame's rows as dicts (its columns need not be identifiers: success_rate_r0.5)."""
    return df.to_dict(orient="records")


def by_planner(summary: pd.DataFrame, settings: dict, condition: str | None = None) -> dict:
    """planner -> its main cell (a summary row, as a dict) in a study's ``condition`` (default:
    its first)."""
    return {r["planner"]: r for r in records(main_rows(summary, settings, condition))}


def study_rates(summary: pd.DataFrame) -> dict:
    """Every cell of a study's summary: 'condition/planner/s<model seed>' -> its ``rate``."""
    return {f"{r['condition']}/{r['planner']}/s{r['model_seed']}": rate(r)
            for r in records(summary)}


# ---------------------------------------------------------------------------- guide runs
def paths(runs: dict) -> dict:
    """(planner, start) -> (leader xy, follower xy, label) for ``guidance_grid``."""
    return {key: (v["traj"]["xl"], v["traj"]["xf"],
                  f"{v['summary']['reason']} ({v['summary']['steps']})")
            for key, v in runs.items()}


def outcomes(runs: dict, planners: list[str], starts: list[str]) -> dict:
    return {p: {s: runs[(p, s)]["summary"]["reason"] for s in starts} for p in planners}


def bench_medians(bench: dict, problem: str, planners: list[str]) -> dict:
    """Planner -> median plan() time per step [ms] under ``problem``, from the timing stage."""
    return {p: bench["planners"][problem][p]["median_ms"] for p in planners}


def bench_starts(bench: dict) -> str:
    """The timing stage's starts in words, e.g. "A, B, C and 20 hard random starts (seed 2027)"."""
    r = bench["random"]
    return (f"{', '.join(bench['named'])} and {r['count']} {r['kind'].replace('_', '-')} random "
            f"starts (seed {r['seed']})")


def bench_source(bench: dict) -> str:
    """How the timing stage measured, for a caption."""
    m = bench["machine"]
    return (f"stage `bench`, `metrics/bench.json`: the whole plan() call, one process and one "
            f"thread on a {m['cores']}-core machine, interleaved by start, load average "
            f"{m['load_before'][0]:.2f} before and {m['load_after'][0]:.2f} after")


def outcome_table(runs: dict, planners: list[str], starts: list[str]) -> Table:
    rows = [[p, *(f"{runs[(p, s)]['summary']['reason']}, {runs[(p, s)]['summary']['steps']} "
                  f"steps, {num(runs[(p, s)]['summary']['final_distance'])} from goal"
                  for s in starts)] for p in planners]
    return Table(["planner", *starts], rows, caption="Outcome of each planner and start")


def bench_table(bench: dict, problem: str, planners: list[str]) -> Table:
    """Planning time per step of each planner under ``problem``, from the timing stage."""
    cells = bench["planners"][problem]
    rows = [[p, num(c["median_ms"]), num(c["p95_ms"]), num(c["max_ms"]), str(c["steps"]),
             str(c["failed_steps"]), f"{c['reached']}/{c['runs']}"]
            for p in planners for c in [cells[p]]]
    return Table(["planner", "median [ms]", "p95 [ms]", "max [ms]", "steps", "failed solves",
                  "reached"], rows,
                 caption=f"Planning time per step over {bench_starts(bench)} "
                         f"({bench_source(bench)})")


def study_table(summary: pd.DataFrame) -> Table:
    rows = [[r.condition, r.planner, "-" if r.model_seed < 0 else str(r.model_seed),
             f"{int(r.successes)}/{int(r.runs)}", f"{100 * r.success_rate:.0f}%",
             pct(r.success_lo, r.success_hi), str(int(r.collision_leader)),
             str(int(r.collision_follower)), str(int(r.max_steps)),
             str(int(r.follower_infeasible)), num(r.median_steps_success),
             num(r.planning_ms_median)]
            for r in summary.itertuples()]
    return Table(["condition", "planner", "model seed", "reached", "rate", "95% CI",
                  "leader collisions", "follower collisions", "max steps", "infeasible",
                  "median steps (reached)", "planning [ms]"], rows)
