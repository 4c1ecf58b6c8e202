"""Figures of the world and of guidance runs (matplotlib, no global pyplot state)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from stackguide.world import World


def draw_world(ax, world: World, resolution: int = 500) -> None:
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


def guidance_figure(world: World, xl: np.ndarray, xf: np.ndarray, title: str) -> Figure:
    """The leader's and the follower's paths, xl and xf (K+1, 4), over the world."""
    fig = Figure(figsize=(5.5, 5.5), layout="constrained")
    ax = fig.subplots()
    draw_world(ax, world)
    for x, colour, name in ((xl, "tab:blue", "leader"), (xf, "tab:red", "follower")):
        ok = np.isfinite(x).all(axis=1)
        ax.plot(x[ok, 0], x[ok, 1], color=colour, linewidth=1.4, label=name)
        ax.plot(x[0, 0], x[0, 1], marker="o", color=colour, linestyle="none")
        ax.quiver(x[0, 0], x[0, 1], x[0, 2], x[0, 3], color=colour, scale=12, width=0.006)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    return fig
