"""Section "Why the paper's leader problem fails", from runs/random_starts*/ and runs/guide/."""

from __future__ import annotations

import numpy as np

from stackguide.report.document import Heading, Paragraph
from stackguide.report.formatting import num, percent, words
from stackguide.report.inputs import LEAD_PAPER_LIKE, LEAD_RS, PAPER_RS, Inputs, ReportConfig
from stackguide.report.sections.common import by_planner, main_rows, rate_range

_STUCK = ("standstill", "pinned")  # the failure kinds of a pair that stopped moving


def _start_geometry(xl0: np.ndarray, xf0: np.ndarray,
                    target: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Leader-follower distance (n,) and the leader's heading off her bearing to the target
    [degrees] (n,) of start states xl0, xf0 (n, 4) = [px, py, cos th, sin th]."""
    d = np.linalg.norm(xl0[:, :2] - xf0[:, :2], axis=1)
    to_goal = np.asarray(target, dtype=float) - xl0[:, :2]
    cos = np.einsum("ij,ij->i", to_goal, xl0[:, 2:4]) / (
        np.linalg.norm(to_goal, axis=1) * np.linalg.norm(xl0[:, 2:4], axis=1))
    return d, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _study_starts(study: dict) -> tuple[np.ndarray, np.ndarray]:
    """The start states (xl0, xf0), (n_starts, 4) each, of a study with trajectories: the
    first run of every start index (every run of one start has the same pair)."""
    first = study["results"].drop_duplicates("start").index.to_numpy()
    return study["traj"]["xl"][first, 0], study["traj"]["xf"][first, 0]


def section(inp: Inputs, cfg: ReportConfig) -> tuple[list, dict]:
    """Why the paper's problem fails: the mechanism, with its numbers from the outputs."""
    rs = inp.studies[PAPER_RS]
    s = rs["settings"]
    world, leader, follower = s["world"], s["leader"], s["follower"]
    turn = leader["horizon"] * world["dt"] * world["w_max"]
    res = main_rows(rs["results"], s)
    failed = res[~res.success.astype(bool)]
    stuck = {k: int((failed.failure == k).sum()) for k in _STUCK}
    share = sum(stuck.values()) / len(failed) if len(failed) else float("nan")
    d, off = _start_geometry(*_study_starts(rs), tuple(world["target"]))
    paper = inp.guide["paper"]
    first = cfg.planners[0]
    xl0 = np.stack([paper[(first, st)]["traj"]["xl"][0] for st in cfg.starts])
    xf0 = np.stack([paper[(first, st)]["traj"]["xf"][0] for st in cfg.starts])
    d_paper, off_paper = _start_geometry(xl0, xf0, tuple(world["target"]))
    lam = leader["switch_distance"]
    # per planner of the guide runs: the ranges of "ours" leave out a study-only baseline
    rates = {name: [c["success_rate"] for p, c in by_planner(
        inp.studies[name]["summary"], inp.studies[name]["settings"]).items()
        if p in cfg.planners] for name in (PAPER_RS, LEAD_RS, LEAD_PAPER_LIKE)}
    numbers = {
        "max_turn_rad": turn, "paper_failures": len(failed),
        "paper_failures_stuck": sum(stuck.values()), "paper_failures_stuck_share": share,
        **{f"paper_failures_{k}": v for k, v in stuck.items()},
        "random_start_distance_median": float(np.median(d)),
        "random_start_far_share": float(np.mean(d > lam)),
        "random_start_facing_away_share": float(np.mean(off > 90)),
        "paper_start_distance": dict(zip(cfg.starts, d_paper.tolist(), strict=True)),
        "paper_start_off_bearing_deg": dict(zip(cfg.starts, off_paper.tolist(), strict=True)),
        "rates": {name: [min(v), max(v)] for name, v in rates.items()},
    }
    text = (
        "The follower copies the leader's heading (his "
        f"alignment term, Q3 = {follower['q_align']:g}) and moves only along his own heading, "
        "toward the projection of her next position onto it. Within her "
        f"{leader['horizon']}-step horizon she turns at most {leader['horizon']} x "
        f"{world['dt']:g} s x {world['w_max']:g} rad/s = {turn:g} rad; her heading has no cost, "
        "and with v = 0 her heading does not move her: facing him, neither moves. Her cost pulls "
        "her to the destination; nothing in it asks for his progress. The outputs show it. Of "
        f"the {len(failed)} runs of the paper's problem that fail from the hard random starts "
        f"(`runs/{PAPER_RS}/`, every planner, main model seed), {sum(stuck.values())} "
        f"({percent(share)}) end with the pair stuck: {stuck['standstill']} standstill (she "
        f"stopped) and {stuck['pinned']} pinned (he is held on an obstacle's margin). These "
        "starts are harder than the paper's: the median leader-follower distance at the start "
        f"is {num(float(np.median(d)))}, {percent(float(np.mean(d > lam)))} of the pairs start "
        f"farther apart than the switch distance lambda = {lam:g} (the mode that sends her back "
        f"to him) and {percent(float(np.mean(off > 90)))} of the leaders face more than 90 "
        f"degrees away from the destination; from {words(cfg.starts)} the pair starts "
        f"{words(num(x) for x in d_paper)} apart and the leader "
        f"{words(f'{x:.0f}' for x in off_paper)} degrees off her bearing to the destination. "
        "From the hard starts the paper's problem reaches in "
        f"{rate_range(rates[PAPER_RS])} of the runs (per planner); ours, which asks for his "
        f"progress, in {rate_range(rates[LEAD_RS])}, and in {rate_range(rates[LEAD_PAPER_LIKE])} "
        f"from the paper-like starts.")
    blocks = [Heading("Why the paper's leader problem fails"), Paragraph(text)]
    return blocks, {"mechanism": numbers}
