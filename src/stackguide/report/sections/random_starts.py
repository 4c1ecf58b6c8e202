"""Section "Beyond the paper: random starts", from runs/random_starts/ (stage random_starts)."""

from __future__ import annotations

from collections.abc import Callable

from matplotlib.figure import Figure

from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph
from stackguide.report.figures import fig_random_outcomes
from stackguide.report.formatting import seeds_text
from stackguide.report.inputs import PAPER_RS, Inputs, ReportConfig
from stackguide.report.sections.common import starts_text, study_rates, study_table


def section(inp: Inputs, cfg: ReportConfig,
            save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """The paper's problem from random starts: its summary and the Koopman planner's outcome
    map; the numbers, every cell's rate."""
    rs = inp.studies[PAPER_RS]
    s = rs["settings"]
    spread = s["spread"]
    spread_text = (f"; the learned planners also with the models of "
                   f"{seeds_text(spread['seeds'])} on the first {spread['starts']} starts"
                   if spread["seeds"] and spread["starts"] else "")
    blocks = [Heading("Beyond the paper: random starts"), Paragraph(
        f"Every planner from the same {starts_text(s['starts'])}, at most "
        f"{s['guidance']['max_steps']} steps; success rates with Wilson 95% intervals"
        f"{spread_text}. Source: `runs/{PAPER_RS}/` (stage `{PAPER_RS}`)."),
        study_table(rs["summary"]),
        FigureBlock(save(fig_random_outcomes(cfg.world, rs["results"], rs["traj"], "koopman",
                                             s["models"]["seed"]),
                         "random_starts_koopman.png"),
                    "Koopman planner: follower start positions by outcome", width_percent=45)]
    return blocks, {PAPER_RS: study_rates(rs["summary"])}
