"""Section "Beyond the paper: robustness", from runs/robustness/ (stage robustness)."""

from __future__ import annotations

from stackguide.report.document import Heading, Paragraph
from stackguide.report.formatting import words
from stackguide.report.inputs import ROBUST, Inputs
from stackguide.report.sections.common import conditions_text, study_rates, study_table


def section(inp: Inputs) -> tuple[list, dict]:
    """The paper's problem with nominal models against a true follower that differs: its
    conditions and summary; the numbers, every cell's rate."""
    rb = inp.studies[ROBUST]
    blocks = [Heading("Beyond the paper: robustness"), Paragraph(
        f"The planners ({words(sorted(rb['settings']['planners']))}) keep their nominal models "
        "while the true follower differs, on "
        f"{rb['settings']['starts']['count']} hard start pairs per condition: "
        f"{conditions_text(rb['settings']['conditions'])}. Source: `runs/{ROBUST}/`; with our "
        "lead planner in the headline section."), study_table(rb["summary"])]
    return blocks, {ROBUST: study_rates(rb["summary"])}
