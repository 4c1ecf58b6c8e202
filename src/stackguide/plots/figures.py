"""Figures of the world and of guidance runs (matplotlib, no global pyplot state)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from stackguide.sim.world import World

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def draw_world(ax: Axes, world: World, resolution: int = 500) -> None:
    """Obstacles (filled: the shapes, dashed: their margin), the box and the target on ax."""
    g = np.linspace(0.0, 10.0, resolution)
    xx, yy = np.meshgrid(g, g)
    p = np.stack([xx, yy], axis=-1)
    bare = World(world.obstacles, 0.0, world.lower, world.upper, world.target)
    ax.contourf(xx, yy, bare.min_clearance(p), levels=[-1e9, 0.0], colors=["0.55"])
    ax.contour(xx, yy, world.min_clearance(p), levels=[0.0], colors=["0.35"],
               linestyles="dashed", linewidths=0.8)
    lo, hi = world.lower, world.upper
    ax.plot([lo, hi, hi, lo, lo], [lo, lo, hi, hi, lo], color="0.3", linewidth=0.8)
    ax.plot(*world.target, marker="*", markersize=14, color="gold", markeredgecolor="k",
            linestyle="none", label="destination")
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    ax.set_aspect("equal")


# a group's followers, in index order (one follower is drawn in the first)
FOLLOWER_COLOURS = ("tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def robots(xl: np.ndarray, xf: np.ndarray) -> list[tuple[np.ndarray, str, str]]:
    """(states (K+1, 4), colour, label) of each robot: the leader (xl (K+1, 4)), then the
    follower (xf (K+1, 4)) or each follower of a group (xf (K+1, k, 4), "follower 0" ...)."""
    if xf.ndim == 2:
        return [(xl, "tab:blue", "leader"), (xf, FOLLOWER_COLOURS[0], "follower")]
    return [(xl, "tab:blue", "leader")] + [
        (xf[:, i], FOLLOWER_COLOURS[i % len(FOLLOWER_COLOURS)], f"follower {i}")
        for i in range(xf.shape[1])]


def draw_paths(ax: Axes, xl: np.ndarray, xf: np.ndarray, legend: bool = True) -> None:
    """The leader's and the followers' paths, xl (K+1, 4) and xf (K+1, 4) or a group's
    (K+1, k, 4), with start markers."""
    for x, colour, name in robots(xl, xf):
        ok = np.isfinite(x).all(axis=1)
        ax.plot(x[ok, 0], x[ok, 1], color=colour, linewidth=1.4, label=name)
        ax.plot(x[0, 0], x[0, 1], marker="o", color=colour, linestyle="none")
        ax.quiver(x[0, 0], x[0, 1], x[0, 2], x[0, 3], color=colour, scale=12, width=0.006)
    if legend:
        ax.legend(loc="lower right", fontsize=8)


def guidance_figure(world: World, xl: np.ndarray, xf: np.ndarray, title: str) -> Figure:
    """The leader's and the followers' paths (``draw_paths``) over the world."""
    fig = Figure(figsize=(5.5, 5.5), layout="constrained")
    ax = fig.subplots()
    draw_world(ax, world)
    draw_paths(ax, xl, xf)
    ax.set_title(title, fontsize=10)
    return fig


def guidance_grid(world: World, runs: dict, planners: list[str], starts: list[str]) -> Figure:
    """Fig. 4: one panel per (planner row, start column); runs[(planner, start)] = (xl, xf,
    label). Missing runs leave an empty panel."""
    fig = Figure(figsize=(3.0 * len(starts), 3.0 * len(planners)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(planners), len(starts), squeeze=False))
    for i, planner in enumerate(planners):
        for j, start in enumerate(starts):
            ax = axes[i, j]
            draw_world(ax, world, resolution=250)
            if (planner, start) in runs:
                xl, xf, label = runs[(planner, start)]
                draw_paths(ax, xl, xf, legend=(i == 0 and j == 0))
                ax.set_title(f"{planner}, {start}: {label}", fontsize=8)
            ax.tick_params(labelsize=6)
    return fig


def animation_frames(world: World, xl: np.ndarray, xf: np.ndarray, title: str,
                     every: int = 2) -> list:
    """PIL images of the run (xl (K+1, 4); xf (K+1, 4) or a group's (K+1, k, 4)) drawn up to
    step k for k = 0, every, 2 every, ..., K.

    The world is drawn once: the layout is made and frozen on the first draw, and each frame
    restores that background and draws only what moves (the paths, the robots, the legend
    above them and the title), by matplotlib's blitting."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    fig = Figure(figsize=(5, 5), layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.subplots()
    draw_world(ax, world, resolution=250)
    paths = robots(xl, xf)
    lines = [ax.plot([], [], color=colour, linewidth=1.4, label=name)[0]
             for _, colour, name in paths]
    dots = [ax.plot([], [], "o", color=colour)[0] for _, colour, _ in paths]
    legend = ax.legend(loc="lower right", fontsize=8)
    steps = list(range(0, len(xl), every))
    if steps[-1] != len(xl) - 1:
        steps.append(len(xl) - 1)
    ax.set_title(f"{title}, step {steps[-1]}", fontsize=10)  # the layout makes room for it
    moving = (*lines, *dots, legend, ax.title)  # in drawing order
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    fig.set_layout_engine("none")  # the layout stays as drawn
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for k in steps:
        for line, dot, (x, _, _) in zip(lines, dots, paths, strict=True):
            ok = np.isfinite(x[:k + 1]).all(axis=1)
            line.set_data(x[:k + 1][ok, 0], x[:k + 1][ok, 1])
            if ok[-1]:
                dot.set_data([x[k, 0]], [x[k, 1]])
        ax.set_title(f"{title}, step {k}", fontsize=10)
        canvas.restore_region(background)
        for artist in moving:
            ax.draw_artist(artist)
        frames.append(Image.frombuffer("RGBA", canvas.get_width_height(),
                                       canvas.buffer_rgba()).convert("P", palette=Image.ADAPTIVE))
    return frames
