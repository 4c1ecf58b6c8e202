"""Section "Prediction of the follower (Fig. 3)", from metrics/ (stage evaluate)."""

from __future__ import annotations

from collections.abc import Callable

from matplotlib.figure import Figure

from stackguide.report import claims as cl
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.figures import fig_error_by_step, fig_prediction_bars, fig_single_trajectory
from stackguide.report.formatting import mean_ci
from stackguide.report.inputs import LEARNERS, Inputs


def section(inp: Inputs, save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """Fig. 3 and the position error at a few steps: the blocks, and those errors per learner
    at the largest N."""
    n_max = inp.n_max
    blocks: list = [Heading("Prediction of the follower (Fig. 3)"), Paragraph(
        "Open-loop predictions from each test trajectory's first state, driven by the leader's "
        "true states and controls. Source: `metrics/` (stage `evaluate`)."),
        FigureBlock(save(fig_prediction_bars(inp.per_model), "fig3a_prediction_10.png"),
                    f"Fig. 3a: state error at step {cl.PAPER_HORIZON} over the paper's test "
                    "trajectories"),
        FigureBlock(save(fig_single_trajectory(inp.single, n_max), "fig3b_single.png"),
                    "Fig. 3b: step-wise error along one test trajectory"),
        FigureBlock(save(fig_error_by_step(inp.steps, n_max), "prediction_by_step.png"),
                    "Beyond Fig. 3: position error against the step over all test "
                    "trajectories, 95% bands over seeds")]
    st = inp.steps[inp.steps.n == n_max]
    ks = [k for k in (1, cl.PAPER_EARLY_STEPS, cl.PAPER_HORIZON, int(st.k.max()))
          if k in set(st.k)] if len(st) else []
    ks = list(dict.fromkeys(ks))
    rows = []
    numbers: dict = {}
    for learner in LEARNERS:
        s = st[st.learner == learner].set_index("k")
        if len(s):
            rows.append([learner] + [mean_ci(s.pos_mean[k], s.pos_lo[k], s.pos_hi[k])
                                     for k in ks])
            numbers.setdefault("prediction", {})[learner] = {
                f"pos_{k}": float(s.pos_mean[k]) for k in ks}
    blocks.append(Table(["learner", *(f"k = {k}" for k in ks)], rows,
                        caption=f"Position error at step k from the trajectory start, whole "
                                f"test set, N = {n_max}: mean [95% CI] over seeds"))
    return blocks, numbers
