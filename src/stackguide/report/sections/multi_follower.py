"""Section "Several followers: one leader guides a group home", from runs/multi_follower/
(stage multi_follower): each group size k its own start sets, every planner of the lead problem
and the herding baseline, success with its Wilson interval, how the others ended, a figure of
success against k and the animation of one run of a group of three."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from stackguide.plots.figures import animation_frames
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import num, pct, words
from stackguide.report.inputs import LEARNERS, MULTI_FOLLOWER, Inputs, ReportConfig
from stackguide.sim.world import World

BASELINES = ("model_based", "no_model", "herding")  # after the learned planners, in this order
GIF_FOLLOWERS = 3  # the animated run guides a group of this many (else the largest k)


def planner_order(planners: list[str]) -> list[str]:
    """The learned planners (in ``LEARNERS`` order), then the baselines, then any other."""
    known = [*LEARNERS, *BASELINES]
    return ([p for p in known if p in planners]
            + sorted(p for p in planners if p not in known))


def section(inp: Inputs, cfg: ReportConfig, save: Callable[[Figure, str], str],
            figures: Path) -> tuple[list, dict]:
    """The study's setting, its table per (k, planner), the figure of success against k, the
    animation; the numbers: per condition, each planner's runs, successes, rate and interval."""
    mf = inp.multi_follower
    settings, summary, results = mf["settings"], mf["summary"], mf["results"]
    sizes = {c["name"]: c["followers"] for c in settings["conditions"]}
    planners = planner_order(sorted(set(summary.planner)))
    # one cell per (condition, planner): a study of groups has no model-seed spread
    cells = {(row.condition, row.planner): row for _, row in summary.iterrows()}
    starts, guidance = settings["starts"], settings["guidance"]
    steps = words(f"{guidance['max_steps'] + guidance['steps_per_follower'] * (k - 1)} "
                  f"(k = {k})" for k in sizes.values())
    blocks = [Heading("Several followers: one leader guides a group home"), Paragraph(
        f"One leader and a group of k followers (k = {words(sizes.values())}); each follower "
        "is the paper's, answering her next state, and also keeps world.separation = "
        f"{num(settings['world']['separation'])} m from every robot along his step, the "
        "followers in index order. Per k, "
        f"{starts['count']} start sets of seed {starts['seed']} (evaluation seed): the leader "
        f"anywhere free, each follower within {num(starts['leader_radius'])} m of her, at least "
        f"{num(starts['min_apart'])} m from her and from each other and "
        f"{num(starts['min_goal_distance'])} m from the destination, headings uniform; every "
        f"planner of a k from the same sets. A run succeeds when every follower is within "
        f"{num(guidance['reach_radius'])} m of the destination at one step with no collision "
        f"and no separation break before; step limits {steps}. The lead planner plans for "
        "the group with each learned model (its calibrated error radii as margins) or with "
        "the exact group (model_based); no_model applies the fixed lead law to the straggler; "
        "herding is Stroembom's collect/drive switch for a leader who attracts "
        "(conf/planner/herding.yaml). Intervals are Wilson 95 %. Planning times are per step "
        f"under the study's parallel load. Source: `runs/{MULTI_FOLLOWER}/`."),
        failure_table(cells, sizes, planners)]
    fig_path = save(fig_success_by_size(cells, sizes, planners), "multi_follower_success.png")
    blocks.append(FigureBlock(fig_path, "Success against the group size k, Wilson 95 % "
                                        "intervals", width_percent=60))
    gif = animate_one_run(cfg.world, mf, results, sizes, cfg.gif.planner, figures)
    if gif is not None:
        path, caption = gif
        blocks.append(FigureBlock(path, caption, width_percent=50))
    numbers = {c: {p: {"runs": int(row.runs), "successes": int(row.successes),
                       "success_rate": float(row.success_rate), "lo": float(row.success_lo),
                       "hi": float(row.success_hi)}
                   for p in planners if (row := cells.get((c, p))) is not None}
               for c in sizes}
    return blocks, {MULTI_FOLLOWER: numbers}


def failure_table(cells: dict, sizes: dict[str, int], planners: list[str]) -> Table:
    """One row per (k, planner) of the summary ``cells`` ((condition, planner) -> row):
    reached of runs with its interval, the median steps of the reached runs, how the others
    ended (the cells' ``failure_<kind>`` counts, in their order: ``guidance.GROUP_FAILURES``),
    the median planning time."""
    rows = []
    for condition, k in sizes.items():
        for planner in planners:
            c = cells.get((condition, planner))
            if c is None:
                continue
            ended = ", ".join(f"{int(c[col])} {col.removeprefix('failure_')}"
                              for col in c.index if col.startswith("failure_") and c[col] > 0
                              ) or "-"
            rows.append([str(k), planner, f"{int(c.successes)}/{int(c.runs)}",
                         pct(c.success_lo, c.success_hi), num(c.median_steps_success),
                         ended, num(c.planning_ms_median)])
    return Table(["k", "planner", "reached", "95 % interval", "median steps (reached)",
                  "the others ended", "median ms per step"], rows)


def fig_success_by_size(cells: dict, sizes: dict[str, int], planners: list[str]) -> Figure:
    """Success rate against k per planner, with its Wilson interval as error bars, from the
    summary ``cells`` ((condition, planner) -> row)."""
    fig = Figure(figsize=(6.0, 3.8), layout="constrained")
    ax = fig.subplots()
    order = sorted(sizes, key=sizes.get)
    width = 0.8 / max(len(planners), 1)
    for j, planner in enumerate(planners):
        ks, rate, lo, hi = [], [], [], []
        for condition in order:
            c = cells.get((condition, planner))
            if c is None:
                continue
            ks.append(sizes[condition])
            rate.append(c.success_rate)
            lo.append(c.success_rate - c.success_lo)
            hi.append(c.success_hi - c.success_rate)
        x = np.arange(len(ks)) + (j - (len(planners) - 1) / 2) * width
        ax.errorbar(x, rate, yerr=[lo, hi], fmt="o", capsize=2, markersize=4, label=planner)
    ax.set_xticks(np.arange(len(order)), [str(sizes[c]) for c in order])
    ax.set_xlabel("followers k")
    ax.set_ylabel("reached and safe")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    return fig


def animate_one_run(world: World, mf: dict, results: pd.DataFrame, sizes: dict[str, int],
                    planner: str, figures: Path) -> tuple[str, str] | None:
    """The GIF of one run of a group of ``GIF_FOLLOWERS`` (else the largest k): ``planner``'s
    first reached run of that k (else its first run; another planner's when it did not run
    there); (its path relative to the report, the caption), or None without a group."""
    groups = {c: k for c, k in sizes.items() if k > 1}
    if not groups:
        return None
    condition = next((c for c, k in groups.items() if k == GIF_FOLLOWERS),
                     max(groups, key=groups.get))
    rows = results[results.condition == condition]
    if planner not in set(rows.planner):
        planner = planner_order(sorted(set(rows.planner)))[0]
    mine = rows[rows.planner == planner]
    reached = mine[mine.success.astype(bool)]
    index = int((reached if len(reached) else mine).index[0])
    row = results.loc[index]
    k, steps = groups[condition], int(row.steps)
    traj = mf["traj"]
    xl, xf = traj["xl"][index, :steps + 1], traj["xf"][index, :steps + 1, :k]
    title = f"{planner}, k = {k}, start set {int(row.start)}"
    frames = animation_frames(world, xl, xf, title)
    gif = figures / f"multi_follower_{planner}_k{k}.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=80, loop=0)
    return (f"figures/{gif.name}", f"Animation: {title}, {row.reason} after {steps} steps")
