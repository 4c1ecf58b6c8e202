"""Section "Our lead planner beside a peer: MPPI", from runs/peer_mppi/<kind>/k<K>/ and the lead
studies (runs/random_starts_lead, runs/random_starts_lead_paper_like) of the same starts."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import num, words
from stackguide.report.inputs import LEAD_PAPER_LIKE, LEAD_RS, Inputs
from stackguide.report.sections.common import by_planner, rate, rate_cell, starts_text

PEER_PLANNERS = ("koopman", "model_based")
SET_LABELS = {"hard": "hard starts", "paper_like": "paper-like starts"}
LEAD_STUDY = {"hard": LEAD_RS, "paper_like": LEAD_PAPER_LIKE}
TIME_RATIO = 5.0  # the target: lead at least MPPI's success at <= 1/5 of its time per step


def _ms(results: pd.DataFrame, planner: str) -> float:
    """The median over a study's runs of ``planner`` of each run's median planning ms."""
    rows = results[results.planner == planner]
    return float(np.median(rows.planning_ms_median)) if len(rows) else float("nan")


def _row(label: str, cell: dict, ms: float) -> list[str]:
    steps = cell["median_steps_success"]
    return [label, rate_cell(cell), num(steps) if steps == steps else "-", num(ms),
            str(int(cell["failure_collision"])), str(int(cell["failure_separation"])),
            str(int(cell["max_steps"]))]


def section(inp: Inputs) -> tuple[list, dict]:
    """Per start set, lead (and the no-model law) beside MPPI at every K; the target's verdict
    per planner and K; the numbers."""
    blocks: list = [Heading("Our lead planner beside a peer: MPPI")]
    numbers: dict = {}
    first = next(iter(next(iter(inp.peer.values())).values()))["settings"]
    mppi = first["leader"]["mppi"]
    ks = sorted(next(iter(inp.peer.values())))
    blocks.append(Paragraph(
        "The peer is MPPI from the maintained library pytorch-mppi (`leader=mppi`, "
        "`src/stackguide/control/mppi.py`): it samples K control sequences of the lead "
        "horizon around its nominal one, weights them by exp(-cost / lambda) and moves the "
        "nominal to their weighted mean. Its costs are the lead planner's own: the same "
        "follower model and conformal radii, the same score and the same continuous-time "
        "safety checks, so the two differ in their search alone. Knobs (chosen on the tuning "
        f"sets): lambda = {mppi['temperature']:g}, noise std {mppi['noise_v']:g} m/s and "
        f"{mppi['noise_w']:g} rad/s. Samples K per step: {words(ks)}; K sets its time per "
        "step. Times are the studies' own (the median over runs of each run's median "
        "planning time, with the study's workers sharing the cores: times under parallel "
        "load; one thread on a quiet machine: `benchmarks/bench_mppi_budget.py`)."))
    for kind, cells in inp.peer.items():
        lead_study = inp.studies[LEAD_STUDY[kind]]
        lead_cells = by_planner(lead_study["summary"], lead_study["settings"])
        settings = next(iter(cells.values()))["settings"]
        same = all(c["settings"]["starts"] == lead_study["settings"]["starts"]
                   for c in cells.values())
        peer_cells = {k: by_planner(c["summary"], c["settings"]) for k, c in cells.items()}
        rows, verdicts, steps, recorded = [], [], [], {}
        for planner in PEER_PLANNERS:
            lead_cell, lead_ms = lead_cells[planner], _ms(lead_study["results"], planner)
            peer_steps = [peer_cells[k][planner]["median_steps_success"] for k in cells]
            steps.append(f"{planner} {num(min(peer_steps))}-{num(max(peer_steps))} for MPPI "
                         f"against {num(lead_cell['median_steps_success'])} for lead")
            rows.append(_row(f"{planner}, lead", lead_cell, lead_ms))
            recorded[planner] = {"lead": {**rate(lead_cell), "ms": lead_ms}}
            for k, cell in cells.items():
                peer_cell = peer_cells[k][planner]
                peer_ms = _ms(cell["results"], planner)
                rows.append(_row(f"{planner}, MPPI K={k}", peer_cell, peer_ms))
                met = (lead_cell["successes"] >= peer_cell["successes"]
                       and lead_ms * TIME_RATIO <= peer_ms)
                recorded[planner][f"k{k}"] = {**rate(peer_cell), "ms": peer_ms,
                                              "target_met": met}
                verdicts.append(
                    f"{planner}, K={k}: lead {int(lead_cell['successes'])} against MPPI "
                    f"{int(peer_cell['successes'])} reached, MPPI at {num(peer_ms / lead_ms, 2)}x "
                    f"lead's time per step: {'met' if met else 'not met'}")
        if "no_model" in lead_cells:
            rows.append(_row("no_model (no model, no search)", lead_cells["no_model"],
                             _ms(lead_study["results"], "no_model")))
        blocks += [Paragraph(
            f"{SET_LABELS[kind].capitalize()}: {starts_text(settings['starts'])}; "
            f"{'the same pairs as' if same else 'other pairs than'} `runs/{LEAD_STUDY[kind]}/`, "
            f"whose lead rows are set beside. Source: `runs/peer_mppi/{kind}/`."),
            Table(["planner, leader", "reached and safe [95% CI]", "median steps (reached)",
                   "planning ms per step", "collisions", "separation breaches", "max_steps"],
                  rows, caption=f"{SET_LABELS[kind]}: lead against MPPI at each K"),
            Paragraph(f"Target (lead reaches at least MPPI's success with at most "
                      f"1/{TIME_RATIO:g} of its time per step), {SET_LABELS[kind]}: "
                      + "; ".join(verdicts) + ". Where MPPI reaches, it takes fewer steps "
                      "(the median steps of the reached runs: " + "; ".join(steps) + ").")]
        numbers[kind] = recorded
    return blocks, {"peer_mppi": numbers}
