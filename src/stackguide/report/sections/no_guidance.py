"""Section "Beyond the paper: the follower without guidance", from runs/no_guidance/."""

from __future__ import annotations

from stackguide.report.document import Heading, Paragraph
from stackguide.report.formatting import num
from stackguide.report.inputs import NO_GUIDANCE, PAPER_RS, Inputs
from stackguide.report.sections.common import max_heading_change, study_rates, study_table


def section(inp: Inputs) -> tuple[list, dict]:
    """The follower alone, the leader standing still: why he never turns, his summary; the
    numbers, every cell's rate."""
    ng = inp.studies[NO_GUIDANCE]
    same = ng["settings"]["starts"] == inp.studies[PAPER_RS]["settings"]["starts"]
    blocks = [Heading("Beyond the paper: the follower without guidance"), Paragraph(
        f"{'The same' if same else 'Other'} {ng['settings']['starts']['count']} start pairs, the "
        "follower alone with his cost minus the leader's terms (distance to her and heading "
        "alignment), the leader standing still, at most "
        f"{ng['settings']['guidance']['max_steps']} steps. By construction he never turns: "
        "without the leader's terms his turn cost is R_w w^2 only (R_w = "
        f"{ng['settings']['follower']['r'][1]:g}), so w = 0 (largest heading change measured: "
        f"{num(max_heading_change(ng['traj']['xf']))} rad). Source: `runs/{NO_GUIDANCE}/`."),
        study_table(ng["summary"])]
    return blocks, {NO_GUIDANCE: study_rates(ng["summary"])}
