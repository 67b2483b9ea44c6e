"""Figures of the studies (matplotlib, written atomically as PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.image import AxesImage

from arte.core.costmap import Costmap
from arte.viz import save_figure


def _costmap_ax(ax: plt.Axes, cm: Costmap, title: str, path_xy: np.ndarray | None) -> AxesImage:
    x0, y0 = cm.spec.origin_xy
    w, h = cm.spec.size_m
    ext = (x0, x0 + w, y0, y0 + h)
    cost = np.where(cm.unknown, np.nan, cm.cost)
    cmap = plt.get_cmap("jet").with_extremes(bad="#e6e6e6")
    im = ax.imshow(
        cost, origin="lower", extent=ext, cmap=cmap, vmin=0, vmax=1, interpolation="nearest"
    )
    rgba = np.zeros((*cm.lethal.shape, 4), np.float32)
    rgba[cm.lethal] = (0.56, 0.0, 1.0, 1.0)
    ax.imshow(rgba, origin="lower", extent=ext, interpolation="nearest")
    if path_xy is not None and len(path_xy):
        ax.plot(path_xy[:, 0], path_xy[:, 1], "w-", lw=0.8, alpha=0.8)
    ax.set_title(title)
    return im


def costmap_figure(
    cm: Costmap, path: Path, title: str, trajectory: np.ndarray | None = None
) -> Path:
    """One costmap (odometry frame) with the constraint map and an (N, 2) trajectory, as PNG."""
    fig, ax = plt.subplots(figsize=(6, 5.4))
    im = _costmap_ax(ax, cm, title, trajectory)
    fig.colorbar(im, ax=ax, label="C_r (0 easiest); grey unknown, violet lethal")
    ax.set_xlabel("x (m, odom)")
    ax.set_ylabel("y (m, odom)")
    return save_figure(fig, path)


def costmap_panels(
    panels: Sequence[tuple[Costmap, str, np.ndarray | None, np.ndarray | None]],
    path: Path,
    title: str,
) -> Path:
    """Costmaps side by side (Fig. 5's layout), each with its constraint map (violet), an
    (N, 2) trajectory and (start, goal) marks, all in that costmap's frame; one colour bar.

    Args:
        panels: (costmap, panel title, trajectory or None, (2, 2) start and goal or None).
        path: the PNG to write.
        title: the figure's title.
    """
    n = len(panels)
    if n == 0:
        raise ValueError("costmap_panels needs at least one panel")
    fig, axes = plt.subplots(1, n, figsize=(6.2 * n, 5.6), squeeze=False)
    im = None
    for ax, (cm, name, traj, marks) in zip(axes[0], panels, strict=True):
        im = _costmap_ax(ax, cm, name, None)
        if traj is not None and len(traj):
            ax.plot(traj[:, 0], traj[:, 1], "-", color="white", lw=2.4)
            ax.plot(traj[:, 0], traj[:, 1], "-", color="crimson", lw=1.3, label="driven")
        if marks is not None and len(marks) == 2:
            ax.plot(*marks[0], "o", color="white", mec="k", label="start")
            ax.plot(*marks[1], "*", color="gold", mec="k", ms=14, label="goal")
        ax.set_xlabel("x (m, odom)")
        ax.set_ylabel("y (m, odom)")
        ax.set_aspect("equal")
        ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    assert im is not None
    fig.colorbar(
        im, ax=list(axes[0]), shrink=0.8, label="C_r (0 easiest); grey unknown, violet lethal"
    )
    fig.suptitle(title)
    return save_figure(fig, path)
