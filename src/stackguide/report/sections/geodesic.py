"""Section "Beyond the paper: the geodesic target cost", from the geodesic guide runs and study."""

from __future__ import annotations

from collections.abc import Callable

from matplotlib.figure import Figure

from stackguide.plots.figures import guidance_grid
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph
from stackguide.report.formatting import words
from stackguide.report.inputs import GEODESIC_RS, Inputs, ReportConfig
from stackguide.report.sections.common import (
    bench_medians,
    bench_table,
    outcome_table,
    outcomes,
    paths,
    study_rates,
    study_table,
)


def section(inp: Inputs, cfg: ReportConfig,
            save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """The paper's problem with the geodesic target term, from the paper's starts and random
    ones; the numbers, each run's outcome, the median planning times and the study's rates."""
    geo = inp.guide["geodesic"]
    gs = inp.studies[GEODESIC_RS]
    blocks = [Heading("Beyond the paper: the geodesic target cost"), Paragraph(
        "The paper's leader cost pulls her along the straight line to the destination, "
        "which has local minima wherever an obstacle faces the destination (the leader "
        "parks at the diamond's vertex from B). Here the target term is instead the "
        "shortest obstacle-free path length to the destination (a Dijkstra distance field "
        "smoothed by a cubic B-spline, conf/leader/geodesic.yaml); everything else is "
        "unchanged. Source: `runs/guide/<planner>/geodesic/`."),
        FigureBlock(save(guidance_grid(cfg.world, paths(geo), cfg.planners, cfg.starts),
                         "guidance_geodesic.png"),
                    "Guidance with the geodesic target cost, one row per planner"),
        outcome_table(geo, cfg.planners, cfg.starts),
        bench_table(inp.bench, "geodesic", cfg.planners),
        Paragraph(
            f"The random-start study's start pairs with the geodesic target cost, "
            f"{words(sorted(gs['settings']['planners']))}. Source: `runs/{GEODESIC_RS}/` (stage "
            f"`{GEODESIC_RS}`)."), study_table(gs["summary"])]
    return blocks, {"guide_geodesic": outcomes(geo, cfg.planners, cfg.starts),
                    "planning_ms_median_geodesic": bench_medians(inp.bench, "geodesic",
                                                                 cfg.planners),
                    GEODESIC_RS: study_rates(gs["summary"])}
