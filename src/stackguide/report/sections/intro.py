"""The paragraphs under the report's title: the profile and the headline, from sections' numbers."""

from __future__ import annotations

from stackguide.report.document import Paragraph
from stackguide.report.inputs import LEAD_PAPER_LIKE, LEAD_RS, PAPER_RS, Inputs, ReportConfig
from stackguide.report.sections import model_buys
from stackguide.report.sections.common import rate_range


def section(inp: Inputs, cfg: ReportConfig, numbers: dict) -> list:
    """The opening paragraphs; ``numbers``: what the sections recorded (the mechanism's rates
    and what the follower model buys)."""
    rates = numbers["mechanism"]["rates"]
    count = inp.studies[PAPER_RS]["settings"]["starts"]["count"]
    return [Paragraph(
        f"Profile **{cfg.profile}**. A reproduction and extension of Zhao & Zhu, *Stackelberg "
        "Game-Theoretic Trajectory Guidance for Multi-Robot Systems with Koopman Operator*. "
        "Every number below was computed by this project's pipeline (`dvc repro`) from the "
        "stage outputs named in each section, and every setting is read from the settings those "
        "outputs carry; nothing is copied from the paper except the paper's own numbers, quoted "
        "as such."), Paragraph(
        "**The headline is ours, and it comes first:** the paper's leader problem rarely guides "
        f"the follower (from {count} random start pairs its planners reach in "
        f"{rate_range(rates[PAPER_RS])} of the runs). Our leader problem, which scores the "
        f"follower's progress instead of the leader's, reaches in {rate_range(rates[LEAD_RS])} "
        f"from the same starts and in {rate_range(rates[LEAD_PAPER_LIKE])} from starts drawn "
        "like the paper's. **What the follower model buys** over the best lead law without one, "
        "paired over the same starts (a reached run is a safe one): "
        f"{model_buys.summary_sentence(numbers['model_buys']['paired'])} The next section "
        "reports the lead planner, the one after what its model buys; then why the paper's "
        "problem fails, the paper's claims judged one by one, and the reproduction in full.")]
