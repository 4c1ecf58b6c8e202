"""Section "Guidance from the paper's starts (Fig. 4)", from runs/guide/*/paper/ (stage guide)."""

from __future__ import annotations

from collections.abc import Callable

from matplotlib.figure import Figure

from stackguide.plots.figures import guidance_grid
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph
from stackguide.report.inputs import Inputs, ReportConfig
from stackguide.report.sections.common import (
    bench_medians,
    bench_table,
    guide_setting,
    model_label,
    outcome_table,
    outcomes,
    paths,
)


def section(inp: Inputs, cfg: ReportConfig,
            save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """Algorithm 1 with the paper's leader problem from starts A, B, C: Fig. 4, the outcomes and
    planning times; the numbers, each run's outcome and each planner's median planning time."""
    paper = inp.guide["paper"]
    blocks = [Heading("Guidance from the paper's starts (Fig. 4)"), Paragraph(
        "Algorithm 1 closed on the true follower (exact best response), at most "
        f"{guide_setting(paper, 'guidance', 'max_steps')} steps; success is the follower within "
        f"{guide_setting(paper, 'guidance', 'reach_radius'):g} of the destination with no "
        f"collision. The leader's receding horizon is {guide_setting(paper, 'leader', 'horizon')}"
        f" steps. Learned planners use {model_label(paper)}. Source: "
        "`runs/guide/<planner>/paper/` (stage `guide`)."),
        FigureBlock(save(guidance_grid(cfg.world, paths(paper), cfg.planners, cfg.starts),
                         "fig4_guidance.png"),
                    "Fig. 4: leader (blue) and follower (red) paths, one row per planner"),
        outcome_table(paper, cfg.planners, cfg.starts),
        bench_table(inp.bench, "paper", cfg.planners)]
    return blocks, {"guide": outcomes(paper, cfg.planners, cfg.starts),
                    "planning_ms_median": bench_medians(inp.bench, "paper", cfg.planners)}
