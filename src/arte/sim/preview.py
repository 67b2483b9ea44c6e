"""Top view of a world: what the LiDAR sees (heights, vegetation, rocks) and what it does not
(ground types, micro-roughness, hidden stones), with start, goal and the reference routes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import io

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from arte.core.io import atomic_write_bytes
from arte.sim.world import SimWorld

_GROUND_COLORS = ["#b08d57", "#9e9e9e", "#5d4037", "#c5b358", "#7b8d8e"]


def draw_preview(world: SimWorld, path: str | Path, dpi: int = 110) -> Path:
    """Write a two-panel PNG top view of `world` to `path`; returns the path."""
    t = world.terrain
    hx, hy = t.half_extent_m
    extent = (-hx, hx, -hy, hy)
    fig, axes = plt.subplots(1, 2, figsize=(13.5, 5.2))

    ax = axes[0]
    im = ax.imshow(
        t.smooth_height, origin="lower", extent=extent, cmap="gray", interpolation="nearest"
    )
    fig.colorbar(im, ax=ax, label="visible height [m]", shrink=0.85)
    veg = np.ma.masked_where(t.vegetation < 0, t.canopy_m)
    ax.imshow(
        veg,
        origin="lower",
        extent=extent,
        cmap="YlGn",
        vmin=0.0,
        vmax=1.0,
        alpha=0.85,
        interpolation="nearest",
    )
    rocks = np.ma.masked_where(~t.rock_mask, np.ones_like(t.canopy_m))
    ax.imshow(
        rocks,
        origin="lower",
        extent=extent,
        cmap=ListedColormap(["#7a1010"]),
        interpolation="nearest",
    )
    ax.set_title(
        f"{world.name}, seed {world.seed}: seen by the LiDAR\nheight, vegetation (green), rocks (red)"
    )

    ax = axes[1]
    names = [g.name for g in t.params.grounds]
    cmap = ListedColormap(_GROUND_COLORS[: len(names)])
    amps = np.array([g.micro_roughness_m for g in t.params.grounds])
    im = ax.imshow(
        t.ground,
        origin="lower",
        extent=extent,
        cmap=cmap,
        vmin=-0.5,
        vmax=len(names) - 0.5,
        interpolation="nearest",
    )
    cb = fig.colorbar(im, ax=ax, ticks=range(len(names)), shrink=0.85)
    cb.ax.set_yticklabels(
        [f"{n} (micro {1000 * a:.0f} mm)" for n, a in zip(names, amps, strict=True)]
    )
    if len(t.stones):
        ax.plot(t.stones[:, 0], t.stones[:, 1], ".", color="black", ms=1.5, label="hidden stones")
    ax.set_title("not seen by the LiDAR\nground type, micro-roughness, hidden stones")

    for ax in axes:
        for name, route in world.routes.items():
            xy = np.asarray(route)
            ax.plot(xy[:, 0], xy[:, 1], "--", lw=1.0, color="tab:blue" if ax is axes[0] else "cyan")
            ax.annotate(name, xy[len(xy) // 2], color="black", fontsize=8)
        ax.plot(world.start[0], world.start[1], "o", color="blue", ms=8, label="start")
        ax.plot(world.goal[0], world.goal[1], "*", color="magenta", ms=12, label="goal")
        ax.set_xlabel("x east (m, world frame)")
        ax.set_ylabel("y north (m, world frame)")
        ax.set_xlim(-hx, hx)
        ax.set_ylim(-hy, hy)
        ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
