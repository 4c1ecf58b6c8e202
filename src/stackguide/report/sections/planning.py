"""Section "Planning time and control cost (Fig. 5)", from runs/guide/*/paper/ (stage guide)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from matplotlib.figure import Figure

from stackguide.plots.figures import animation_frames
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading
from stackguide.report.figures import fig_planning
from stackguide.report.inputs import Inputs, ReportConfig
from stackguide.report.sections.common import guide_setting


def section(inp: Inputs, cfg: ReportConfig, save: Callable[[Figure, str], str],
            figures: Path) -> list:
    """Fig. 5 from the detail start, and the animation of one run (written into ``figures``,
    the report's figures folder)."""
    paper = inp.guide["paper"]
    leader_r = guide_setting(paper, "leader", "r")
    blocks = [Heading(f"Planning time and control cost from start {cfg.detail_start} (Fig. 5)"),
              FigureBlock(save(fig_planning(paper, cfg.planners, cfg.detail_start, leader_r),
                               "fig5_planning.png"),
                          "Fig. 5: (a) planning time per step, (b) cumulative leader control "
                          "cost")]
    run = paper[(cfg.gif.planner, cfg.gif.start)]["traj"]
    frames = animation_frames(cfg.world, run["xl"], run["xf"],
                              f"{cfg.gif.planner}, start {cfg.gif.start}")
    gif = figures / f"guidance_{cfg.gif.planner}_{cfg.gif.start}.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=80, loop=0)
    blocks.append(FigureBlock(f"figures/{gif.name}", f"Animation: {cfg.gif.planner} from start "
                                                     f"{cfg.gif.start}", width_percent=50))
    return blocks
