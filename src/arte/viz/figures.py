"""Figures of the studies (matplotlib, written atomically as PNG).

One style for every costmap picture (Fig. 5, `bag`'s snapshots, `navigate`'s trajectory.png):
the cost on a perceptually uniform colour map (`COST_CMAP`, viridis: dark violet at 0, yellow
at 1), unknown cells grey (`UNKNOWN_RGBA`), lethal cells magenta (`LETHAL_RGBA`), a colour no
cost takes (its distance to the nearest colour of the map is checked in the tests). Every
axis names its frame: "world" where the costmap is drawn through its odom -> world transform
(the simulator's frame, the one of `trajectory.png` and of the demo's `env_*.png`), "odom"
where no transform is known (a bag).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import Colormap, ListedColormap
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.patches import Patch
from matplotlib.transforms import Affine2D

from arte.core.costmap import Costmap
from arte.viz import save_figure

COST_CMAP = "viridis"
"""The cost's colour map: perceptually uniform, dark violet (0, easiest) to yellow (1)."""
UNKNOWN_RGBA = (0.62, 0.62, 0.62, 1.0)
"""Unknown cells: mid grey (no hue, lighter than the low costs, darker than the high ones)."""
LETHAL_RGBA = (1.0, 0.0, 1.0, 1.0)
"""Lethal cells: magenta, far from every colour of `COST_CMAP` (no cost is drawn in it)."""
COLORBAR_LABEL = "cost C_r (0 easiest); grey: unknown, magenta: lethal"


def cost_cmap() -> Colormap:
    """`COST_CMAP` with NaN (unknown cells) drawn in `UNKNOWN_RGBA`."""
    return plt.get_cmap(COST_CMAP).with_extremes(bad=UNKNOWN_RGBA)


def lethal_cmap() -> Colormap:
    """A one-colour map: `LETHAL_RGBA`."""
    return ListedColormap([LETHAL_RGBA])


def frame_labels(ax: plt.Axes, frame: str) -> None:
    """x and y axis labels that name the frame ("world" or "odom")."""
    ax.set_xlabel(f"x (m, {frame} frame)")
    ax.set_ylabel(f"y (m, {frame} frame)")


def draw_costmap(
    ax: plt.Axes, cm: Costmap, to_world: Sequence[float] | np.ndarray | None = None
) -> AxesImage:
    """Draw `cm` on `ax`: cost, unknown grey, lethal magenta. `to_world`: the (x, y, yaw)
    odom -> world transform to draw it in the world frame (None: in its own frame). Returns the
    cost image (for a colour bar)."""
    x0, y0 = cm.spec.origin_xy
    w, h = cm.spec.size_m
    ext = (x0, x0 + w, y0, y0 + h)
    tr = ax.transData
    if to_world is not None:
        x, y, yaw = (float(v) for v in to_world)
        tr = Affine2D().rotate(yaw).translate(x, y) + ax.transData
    cost = np.where(cm.unknown, np.nan, cm.cost.astype(np.float64))
    im = ax.imshow(
        cost,
        origin="lower",
        extent=ext,
        cmap=cost_cmap(),
        vmin=0,
        vmax=1,
        interpolation="nearest",
        transform=tr,
    )
    lethal = np.ma.masked_where(~cm.lethal, np.ones(cm.lethal.shape))
    ax.imshow(
        lethal,
        origin="lower",
        extent=ext,
        cmap=lethal_cmap(),
        vmin=0,
        vmax=1,
        interpolation="nearest",
        transform=tr,
    )
    if to_world is not None:
        corners = np.array([[ext[0], ext[2]], [ext[1], ext[2]], [ext[1], ext[3]], [ext[0], ext[3]]])
        x, y, yaw = (float(v) for v in to_world)
        c, s = math.cos(yaw), math.sin(yaw)
        wc = corners @ np.array([[c, s], [-s, c]]) + (x, y)
        ax.set_xlim(wc[:, 0].min(), wc[:, 0].max())
        ax.set_ylim(wc[:, 1].min(), wc[:, 1].max())
    return im


def legend_patches() -> list[Patch]:
    """Legend entries for the unknown and lethal colours."""
    return [
        Patch(facecolor=UNKNOWN_RGBA, edgecolor="k", lw=0.5, label="unknown"),
        Patch(facecolor=LETHAL_RGBA, edgecolor="k", lw=0.5, label="lethal"),
    ]


def costmap_figure(
    cm: Costmap, path: Path, title: str, trajectory: np.ndarray | None = None
) -> Path:
    """One costmap in its own (odometry) frame with the constraint map and an (N, 2)
    trajectory in the same frame, as PNG."""
    fig, ax = plt.subplots(figsize=(6, 5.4))
    im = draw_costmap(ax, cm)
    if trajectory is not None and len(trajectory):
        ax.plot(trajectory[:, 0], trajectory[:, 1], "w-", lw=0.8, alpha=0.8)
    ax.set_title(f"{title} (odom frame)")
    fig.colorbar(im, ax=ax, label=COLORBAR_LABEL)
    frame_labels(ax, "odom")
    return save_figure(fig, path)


@dataclass(frozen=True, slots=True)
class MapPanel:
    """One panel of `costmap_panels`.

    Attributes:
        costmap: the costmap, in its own (odometry) frame.
        title: the panel's title.
        trajectory: (N, 2) points to draw as the driven line, in the figure's frame, or None.
        marks: (2, 2) start and goal in the figure's frame, or None.
        to_world: (x, y, yaw) odom -> world of the costmap, to draw it in the world frame
            (None: the figure is in the costmap's frame).
        obstacles: (M, 2) points of the true obstacles in the figure's frame, or None.
        obstacles_label: their legend entry.
    """

    costmap: Costmap
    title: str
    trajectory: np.ndarray | None = None
    marks: np.ndarray | None = None
    to_world: np.ndarray | None = None
    obstacles: np.ndarray | None = None
    obstacles_label: str = "true obstacle"


def costmap_panels(
    panels: Sequence[MapPanel], path: Path, title: str, ncols: int | None = None
) -> Path:
    """`panels_figure` written as PNG to `path`."""
    return save_figure(panels_figure(panels, title, ncols), path)


def panels_figure(panels: Sequence[MapPanel], title: str, ncols: int | None = None) -> Figure:
    """Costmaps in a grid of `ncols` columns (Fig. 5's layout; default: all in one row), each
    with its constraint map, trajectory, (start, goal) marks and true obstacles; one colour
    bar and one legend (below the panels, so that it hides no map). The frame is the world's where every panel has `to_world` (then all panels show the
    same world window), else "odom"; the axes and the title name it.
    """
    n = len(panels)
    if n == 0:
        raise ValueError("costmap_panels needs at least one panel")
    frame = "world" if all(p.to_world is not None for p in panels) else "odom"
    if frame == "odom" and any(p.to_world is not None for p in panels):
        raise ValueError("costmap_panels: every panel or none must have to_world")
    cols = n if ncols is None else max(1, min(ncols, n))
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 5.6 * rows), squeeze=False)
    im = None
    legend: dict[str, object] = {}
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_axis_off()
            continue
        p = panels[k]
        im = draw_costmap(ax, p.costmap, p.to_world)
        if p.obstacles is not None and len(p.obstacles):
            ob = np.asarray(p.obstacles, np.float64).reshape(-1, 2)
            ax.plot(ob[:, 0], ob[:, 1], "x", color="white", ms=5, mew=2.4)
            ax.plot(ob[:, 0], ob[:, 1], "x", color="black", ms=5, mew=1.1, label=p.obstacles_label)
        if p.trajectory is not None and len(p.trajectory):
            ax.plot(p.trajectory[:, 0], p.trajectory[:, 1], "-", color="white", lw=2.4)
            ax.plot(p.trajectory[:, 0], p.trajectory[:, 1], "-", color="crimson", lw=1.3,
                    label="driven")  # fmt: skip
        if p.marks is not None and len(p.marks) == 2:
            ax.plot(*p.marks[0], "o", color="white", mec="k", label="start")
            ax.plot(*p.marks[1], "*", color="gold", mec="k", ms=14, label="goal")
        ax.set_title(p.title, fontsize=10)
        frame_labels(ax, frame)
        ax.set_aspect("equal")
        handles, labels = ax.get_legend_handles_labels()
        for h, lab in zip(handles, labels, strict=True):
            legend.setdefault(lab, h)
    assert im is not None
    if frame == "world":  # one view for all: the union of the maps' world extents
        used = list(axes.flat)[:n]
        x_lo = min(a.get_xlim()[0] for a in used)
        x_hi = max(a.get_xlim()[1] for a in used)
        y_lo = min(a.get_ylim()[0] for a in used)
        y_hi = max(a.get_ylim()[1] for a in used)
        for a in used:
            a.set_xlim(x_lo, x_hi)
            a.set_ylim(y_lo, y_hi)
    fig.colorbar(im, ax=list(axes.flat), shrink=0.8, label=COLORBAR_LABEL)
    handles = [*legend.values(), *legend_patches()]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.suptitle(title if f"{frame} frame" in title else f"{title} ({frame} frame)")
    return fig
