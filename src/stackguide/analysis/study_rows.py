"""A study's rows: one per closed-loop run (results.csv: ``result_row``, or ``error_row`` for
a run that raised) and one per cell of runs (summary.csv: ``summarize_runs``)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from stackguide.analysis.jobs import Job, follower_states
from stackguide.analysis.sampling import wilson_interval
from stackguide.analysis.study_config import NO_LEADER
from stackguide.control.guidance import (
    COLLISIONS,
    FAILURES,
    GROUP_FAILURES,
    SUCCESS_RADII,
    GuidanceRun,
    classify_group_run,
    classify_run,
    summarize,
)
from stackguide.control.problem import LeaderSpec
from stackguide.sim.world import World, heading_state

ERROR = "error"  # reason and failure of a run that raised


def result_row(job: Job, run: GuidanceRun, world: World, leader: LeaderSpec,
               build: float) -> dict:
    """The row of a finished run (one line of results.csv, plus its trajectories ``xl``,
    ``xf`` (K+1, 4), a group's (K+1, k, 4)): ``summarize``'s numbers (a group's: the group's),
    the job's labels, ``collision``, ``build_seconds`` [s], ``classify_run``'s failure kind and
    radii, ``error_message`` "". A run of a study of groups (``job.group``, k >= 1) is judged
    by the group's rules (``classify_group_run``), and its row also has ``followers`` (k) and
    ``home`` (how many of them ended within ``SUCCESS_RADII[0]`` of the destination)."""
    row = summarize(run, world, leader) | _labels(job)
    each = row.pop("followers", None) or [row]
    row.update(collision=row["reason"] in COLLISIONS, build_seconds=build)
    if job.group:
        row |= {"followers": job.followers,
                "home": sum(f["final_distance"] <= SUCCESS_RADII[0] for f in each)}
        row |= classify_group_run(run, world, leader)
    else:
        row |= classify_run(run, world, leader, guided=job.planner != NO_LEADER)
    row.update(error_message="", xl=run.xl, xf=run.xf)
    return row


def _labels(job: Job) -> dict:
    return {"planner": job.planner,
            "model_seed": -1 if job.model_seed is None else job.model_seed,
            "start": job.start, "condition": job.condition}


def error_row(job: Job, message: str, build: float = float("nan")) -> dict:
    """The row of a run that raised: reason and failure ``error``, the one-line message, no
    success, NaN for every number (pandas fills the missing ones), the start states as its
    trajectories (1, 4) each (a group's x^F (1, k, 4))."""
    row = {"success": False, "reason": ERROR, "steps": float("nan"), **_labels(job),
           "collision": False, "build_seconds": build, "failure": ERROR,
           "min_distance": float("nan")}
    row |= {f"success_r{r}": False for r in SUCCESS_RADII}
    if job.group:
        row |= {"followers": job.followers, "home": 0}
    row.update(error_message=message, xl=heading_state(*job.leader0)[None],
               xf=follower_states(job)[None])
    return row


def one_line(err: BaseException, limit: int = 500) -> str:
    """'Type: message' on one line (whitespace runs collapsed), at most ``limit`` characters."""
    text = " ".join(f"{type(err).__name__}: {err}".split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _median(values: list[float]) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def summarize_runs(rows: list[dict]) -> list[dict]:
    """Per (condition, planner, model seed): runs, successes, success rate with its Wilson 95%
    interval, collisions of each robot, other reasons, medians of the successful runs; the
    count of each failure kind of ``guidance.classify_run`` (``failure_<kind>``, errors
    included), the success rate within 0.5 and 1.0 (``success_rate_r<r>`` with its interval
    ``success_r<r>_lo/hi``) and the median ``min_distance``. Error rows count as runs that did
    not succeed; the medians and solver counts are over the other runs (NaN when none)."""
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        cells[(r["condition"], r["planner"], r["model_seed"])].append(r)
    out = []
    for (condition, planner, seed), rs in cells.items():
        reasons = [r["reason"] for r in rs]
        failures = [r["failure"] for r in rs]
        ran = [r for r in rs if r["failure"] != ERROR]
        wins = [r for r in rs if r["success"]]
        lo, hi = wilson_interval(len(wins), len(rs))
        cell = {
            "condition": condition, "planner": planner, "model_seed": seed, "runs": len(rs),
            "successes": len(wins), "success_rate": len(wins) / len(rs),
            "success_lo": lo, "success_hi": hi,
            "collision_leader": reasons.count("collision_leader"),
            "collision_follower": reasons.count("collision_follower"),
            "separation": reasons.count("separation"),
            "follower_infeasible": reasons.count("follower_infeasible"),
            "max_steps": reasons.count("max_steps"),
            "median_steps_success": _median([r["steps"] for r in wins]),
            "median_control_cost_success": _median([r["control_cost"] for r in wins]),
            "planning_ms_median": _median([r["planning_ms_median"] for r in ran]),
            "failed_solves": int(sum(r["failed_solves"] for r in ran)),
            "unsafe_steps": int(sum(r["unsafe_steps"] for r in ran)),
        }
        kinds = GROUP_FAILURES if any("followers" in r for r in rs) else FAILURES
        cell |= {f"failure_{kind}": failures.count(kind) for kind in kinds if kind}
        for radius in SUCCESS_RADII:
            k = sum(bool(r[f"success_r{radius}"]) for r in rs)
            lo, hi = wilson_interval(k, len(rs))
            cell |= {f"successes_r{radius}": k, f"success_rate_r{radius}": k / len(rs),
                     f"success_r{radius}_lo": lo, f"success_r{radius}_hi": hi}
        cell["median_min_distance"] = _median([r["min_distance"] for r in ran])
        for key in ("min_swept_clearance_leader", "min_swept_clearance_follower",
                    "min_separation"):  # the least over the cell's runs
            cell[key] = min((r[key] for r in ran), default=float("nan"))
        out.append(cell)
    return out
