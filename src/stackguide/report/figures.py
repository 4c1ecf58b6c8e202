"""The report's figures: Fig. 3 (stage evaluate), Fig. 5 (stage guide), random-start outcomes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from stackguide.plots.figures import draw_world
from stackguide.report import claims as cl
from stackguide.report.inputs import LEARNERS
from stackguide.sim.world import World

COLOURS = {"koopman": "tab:blue", "nn": "tab:orange", "dmd": "tab:green", "edmdc": "tab:purple",
           "model_based": "tab:red", "koopman_paper": "tab:gray", "no_model": "tab:brown"}


def fig_prediction_bars(per_model: pd.DataFrame) -> Figure:
    """Fig. 3a: the error at step 10 of the paper's protocol (its test trajectories), mean over
    seeds with a 95% t-interval, per learner and data size."""
    from stackguide.analysis.prediction import mean_interval

    fig = Figure(figsize=(7, 3.6), layout="constrained")
    ax = fig.subplots()
    sizes = sorted(per_model.n.unique())
    learners = [lr for lr in LEARNERS if lr in set(per_model.learner)]
    width = 0.8 / len(learners)
    for i, learner in enumerate(learners):
        means, errs = [], []
        for n in sizes:
            v = per_model[(per_model.learner == learner) & (per_model.n == n)].paper_state
            mean, _, _, hi = mean_interval(v.to_numpy()) if len(v) else (np.nan,) * 4
            means.append(mean)
            errs.append(hi - mean)
        ax.bar(np.arange(len(sizes)) + (i - (len(learners) - 1) / 2) * width, means, width,
               yerr=errs, capsize=3, label=learner, color=COLOURS[learner])
    ax.set_xticks(np.arange(len(sizes)), [f"N = {n}" for n in sizes])
    ax.set_ylabel(f"state error at step {cl.PAPER_HORIZON}")
    ax.set_title(f"{cl.PAPER_HORIZON}-step prediction error, the paper's test trajectories "
                 "(95% CI over seeds)", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_single_trajectory(single: pd.DataFrame, n: int) -> Figure:
    """Fig. 3b: step-wise error along one test trajectory, the first seed's models at N = n."""
    fig = Figure(figsize=(5, 3.6), layout="constrained")
    ax = fig.subplots()
    seed = int(single.seed.min()) if len(single) else 0
    for learner in LEARNERS:
        s = single[(single.learner == learner) & (single.n == n) & (single.seed == seed)]
        if len(s):
            ax.plot(s.k, s.state, marker="o", label=learner, color=COLOURS[learner])
    ax.set_xlabel("prediction step k")
    ax.set_ylabel("state error")
    ax.set_title(f"One test trajectory, N = {n}, seed {seed}", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_error_by_step(steps: pd.DataFrame, n: int) -> Figure:
    """Position error against the prediction step over the whole test set, mean and 95% band
    over seeds, per learner at N = n."""
    fig = Figure(figsize=(6, 3.6), layout="constrained")
    ax = fig.subplots()
    for learner in LEARNERS:
        s = steps[(steps.learner == learner) & (steps.n == n)].sort_values("k")
        if len(s):
            ax.plot(s.k, s.pos_mean, label=learner, color=COLOURS[learner])
            ax.fill_between(s.k, s.pos_lo, s.pos_hi, alpha=0.25, color=COLOURS[learner])
    ax.set_xlabel("prediction step k")
    ax.set_ylabel("position error")
    ax.set_title(f"Open-loop position error, whole test set, N = {n}", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_planning(guide: dict, planners: list[str], start: str,
                 leader_r: Sequence[float]) -> Figure:
    """Fig. 5: planning time per step (a) and cumulative control cost (b) from one start."""
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax_t, ax_c = fig.subplots(1, 2)
    r = np.asarray(leader_r)
    for planner in planners:
        traj = guide[(planner, start)]["traj"]
        ax_t.plot(1e3 * traj["solve_time"], label=planner, color=COLOURS[planner], lw=1)
        ax_c.plot(np.cumsum((traj["ul"] ** 2) @ r), label=planner, color=COLOURS[planner])
    ax_t.set_yscale("log")
    ax_t.set_xlabel("step")
    ax_t.set_ylabel("planning time per step [ms]")
    ax_t.set_title(f"(a) planning time, start {start}", fontsize=10)
    ax_c.set_xlabel("step")
    ax_c.set_ylabel("cumulative leader control cost")
    ax_c.set_title(f"(b) cumulative control cost, start {start}", fontsize=10)
    ax_t.legend(fontsize=8)
    return fig


def fig_random_outcomes(world: World, results: pd.DataFrame, trajectories: dict, planner: str,
                        seed: int, problem: str = "") -> Figure:
    """Follower start positions of a random-start study, coloured by the run's outcome
    (``planner`` with the models of ``seed``; ``problem`` names the leader problem)."""
    fig = Figure(figsize=(4.5, 4.5), layout="constrained")
    ax = fig.subplots()
    draw_world(ax, world, resolution=250)
    rows = results[(results.planner == planner) & (results.model_seed == seed)]
    colours = {"reached": "tab:green", "max_steps": "tab:orange"}
    for reason, g in rows.groupby("reason"):
        xf = trajectories["xf"][g.index.to_numpy(), 0]
        ax.plot(xf[:, 0], xf[:, 1], "o", ms=4, linestyle="none", label=reason,
                color=colours.get(reason, "tab:red"))
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"{planner}{f' ({problem})' if problem else ''}: follower starts by outcome",
                 fontsize=10)
    return fig
