"""Section: what the follower model buys, every lead planner against the no-model law, paired
over the same starts (``analysis.paired``), and the error bounds the learned planners keep
(``analysis.conformal``, stage ``calibrate``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from stackguide.analysis.paired import BASELINE, paired_rows, verdict
from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import num, words


def _count(row: dict, key: str) -> str:
    return f"{row[key]}/{row['runs']}"


def _metres(x: float) -> str:
    return num(x, 2) if x == x else "-"


def paired_table(rows: Sequence[dict], label: str) -> Table:
    """One row per planner: reached by it and by the baseline, the discordant pairs and their
    sign test, the paired medians of steps and control cost saved, the unsafe ends, the least
    separation and swept clearance, the verdict."""
    return Table(
        ["planner", "reached", f"{BASELINE} reached", "gained / lost (p)",
         "steps saved (median)", "control cost saved (median)", f"unsafe ends (vs {BASELINE})",
         "least separation m", "least swept clearance m", "verdict"],
        [[r["planner"], _count(r, "reached"), _count(r, "reached_baseline"),
          f"{r['gained']} / {r['lost']} ({num(r['p_value'], 2)})",
          num(r["median_steps_saved"]), num(r["median_cost_saved"]),
          f"{r['unsafe_ends']} (vs {r['unsafe_ends_baseline']})",
          _metres(r["min_separation"]), _metres(r["min_swept_clearance_follower"]),
          verdict(r)] for r in rows],
        caption=f"{label}: each planner against {BASELINE} from the same start pairs")


def _span(values: Sequence[float]) -> str:
    """'a to b' over the finite values (one value alone; '-' without any)."""
    finite = [v for v in values if v == v]
    if not finite:
        return "-"
    lo, hi = min(finite), max(finite)
    return num(lo) if num(lo) == num(hi) else f"{num(lo)} to {num(hi)}"


def summary_sentence(sets: Mapping[str, Sequence[dict]]) -> str:
    """What the model buys, set by set, in words: the planners whose model reaches more, fewer,
    or no differently from the no-model law (sign test at 0.05); the paired medians of steps
    and control cost saved where both reached, over the planners; the unsafe ends of each."""
    parts = []
    for label, rows in sets.items():
        said = []
        for v, phrase in (("more reached", "reached more often than"),
                          ("fewer reached", "reached less often than"),
                          ("no difference in reaching", "not told apart in reaching from")):
            planners = [r["planner"] for r in rows if verdict(r) == v]
            if planners:
                said.append(f"{words(planners)} {phrase} {BASELINE}")
        said.append("where both reached, steps saved "
                    f"{_span([r['median_steps_saved'] for r in rows])} and control cost saved "
                    f"{_span([r['median_cost_saved'] for r in rows])} (paired medians)")
        said.append(f"unsafe ends {_span([r['unsafe_ends'] for r in rows])} a planner against "
                    f"{rows[0]['unsafe_ends_baseline']} for {BASELINE}")
        parts.append(f"{label}: " + "; ".join(said))
    return ". ".join(parts) + "."


def bound_steps(horizon: int) -> list[int]:
    """The k the bounds table shows: 1, the middle and the last of the horizon."""
    return sorted({1, (horizon + 1) // 2, horizon})


def bounds_table(bounds: Mapping[str, dict], world: str) -> Table:
    """Per learner: its k-step error radii at ``bound_steps`` and the held-out coverage range
    over every k (all learners calibrated over the same horizon), in ``world``."""
    steps = bound_steps(max(len(b["radius_m"]) for b in bounds.values()))
    rows = []
    for learner, b in bounds.items():
        cov = b["coverage"]
        rows.append([learner, *(_metres(b["radius_m"][k - 1]) for k in steps),
                     f"{num(min(cov), 3)}-{num(max(cov), 3)}", num(1 - b["delta"], 3)])
    return Table(["learner", *(f"r_{k} m" for k in steps),
                  f"held-out coverage, k = 1..{steps[-1]}", "target"], rows,
                 caption=f"{world}: split-conformal radii of the k-step position error "
                         "(calibration runs) and their coverage on held-out closed-loop runs")


def section(studies: Mapping[str, tuple[pd.DataFrame, int]],
            bounds: Mapping[str, Mapping[str, dict]]) -> tuple[list, dict]:
    """``studies``: label -> (a lead study's results.csv, whose runs include ``no_model``, and
    its main model seed); ``bounds``: world label -> learner -> its calibration.json. Returns
    the blocks and the numbers: per label the paired rows, per world and learner its radii and
    coverage."""
    sets = {label: paired_rows(results, seed) for label, (results, seed) in studies.items()}
    blocks: list = [
        Heading("What the follower model buys"),
        Paragraph(
            f"Every lead planner against `{BASELINE}`, the best lead law that uses no model of "
            "the follower (one fixed lead policy, no rollout, no search), closed on the same "
            "true follower from the same start pairs. A run that reached had no collision and "
            "no separation breach on the way (either ends it), so reached means reached and "
            "safe. Gained / lost count the starts only the planner, or only the baseline, "
            "reached; p is the exact two-sided sign test on them. Steps and control cost saved "
            "are paired medians (baseline minus planner) over the starts both reached. "
            f"**{summary_sentence({k: v for k, v in sets.items() if v})}**")]
    for label, rows in sets.items():
        if rows:
            blocks.append(paired_table(rows, label))
    blocks.append(Paragraph(
        "The learned planners keep these radii around their predictions of the follower: the "
        "first step along his observed heading, within r_1 of the predicted run; later steps "
        "judged on the prediction itself (`control/lead.py`). Sources: "
        "`runs/calibrate/<learner>/calibration.json` and "
        "`runs/cluttered/calibrate/<learner>/calibration.json` (stages `calibrate`, "
        "`calibrate_cluttered`)."))
    blocks += [bounds_table(b, world) for world, b in bounds.items() if b]
    numbers = {"paired": sets,
               "bounds": {world: {learner: {"radius_m": list(c["radius_m"]),
                                            "coverage": list(c["coverage"]),
                                            "delta": c["delta"]}
                                  for learner, c in b.items()}
                          for world, b in bounds.items()}}
    return blocks, numbers
