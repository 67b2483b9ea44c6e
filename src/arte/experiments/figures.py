"""Figures of the studies (matplotlib, written atomically as PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


def demo_figures(
    out: Path,
    env: str,
    case: Any,
    labels: dict[str, str],
    scores: Sequence[Any],
) -> list[Path]:
    """The Fig. 5 layout, the learning curve and the truth comparison of one evaluation case
    (`evaluate.CaseResult` with its costmaps); returns the paths.

    The costmaps are drawn in the odometry frame they live in; the driven trajectory and the
    scored places (world frame, truth) are mapped into it with the simulator's transform.
    """
    images: list[Path] = []
    to_odom = case.costmaps["_odom_to_world"].inverse()

    def odom_xy(xy: np.ndarray) -> np.ndarray:
        return to_odom.transform_points(np.column_stack([xy, np.zeros(len(xy))]))[:, :2]

    pxy = odom_xy(case.trajectory) if case.trajectory is not None else None
    places = odom_xy(case.places)
    spearman = {s.method: s.spearman.estimate for s in scores if s.group == "pooled"}

    fig = plt.figure(figsize=(16, 8.5))
    grid = fig.add_gridspec(2, 3, width_ratios=[1.25, 1, 1])
    for row, name in enumerate(("env_offline.png", "env_online.png")):
        ax = fig.add_subplot(grid[row, 0])
        img = plt.imread(out / name)
        ax.imshow(img[:, : img.shape[1] // 2])  # the left panel: what the LiDAR sees
        ax.axis("off")
        ax.set_title(f"{env} {'offline (previous)' if row == 0 else 'online (current)'}")
    names = list(labels)
    im = None
    for k, (r, c) in enumerate([(0, 1), (0, 2), (1, 1), (1, 2)]):
        ax = fig.add_subplot(grid[r, c])
        if k < len(names):
            m = names[k]
            im = _costmap_ax(
                ax, case.costmaps[m], f"{labels[m]}  (Spearman vs truth {spearman[m]:.2f})", pxy
            )
            ax.scatter(places[:, 0], places[:, 1], s=9, facecolors="none", edgecolors="k", lw=0.6)
        else:
            cm = case.costmaps[names[1]]
            x0, y0 = cm.spec.origin_xy
            w, h = cm.spec.size_m
            unc = np.where(cm.unknown, np.nan, cm.uncertainty)
            im2 = ax.imshow(
                unc,
                origin="lower",
                extent=(x0, x0 + w, y0, y0 + h),
                cmap=plt.get_cmap("magma").with_extremes(bad="#e6e6e6"),
                vmin=0,
                vmax=1,
            )
            ax.set_title(f"{labels[names[1]]}: uncertainty (entropy / log K)")
            fig.colorbar(im2, ax=ax, shrink=0.8)
        ax.set_xlabel("x (m, odom frame)")
    if im is not None:
        fig.colorbar(
            im, ax=fig.axes[2:4], shrink=0.8, label="cost (blue low, red high); violet: constraint"
        )
    fig.suptitle(
        "Costmaps after the online drive (paper Fig. 5 layout); circles: the scored places"
    )
    images.append(save_figure(fig, out / "costmaps.png"))

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    axes[0].plot(case.off_losses, "k.-")
    axes[0].set_title("Off model: training loss per epoch")
    axes[0].set_xlabel("epoch")
    steps = np.asarray(case.steps.get("eru", []), float).reshape(-1, 2)
    if len(steps):
        losses, ent = steps[:, 0], steps[:, 1]
        k = max(1, losses.size // 30)
        smooth = np.convolve(losses, np.ones(k) / k, mode="valid")
        axes[1].plot(losses, color="#bbbbbb", lw=0.8, label="per step")
        axes[1].plot(np.arange(smooth.size) + k - 1, smooth, "C0", label=f"mean of {k}")
        axes[1].legend()
        axes[2].plot(ent, "C3", lw=0.8)
    axes[1].set_title("ERU online: loss L = CE + penalty")
    axes[1].set_xlabel("learning step")
    axes[2].set_title("ERU online: entropy σ of the batch")
    axes[2].set_xlabel("learning step")
    images.append(save_figure(fig, out / "learning_curve.png"))

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    oc, nc = np.asarray(case.offline_costs, float), np.asarray(case.online_costs, float)
    top = float(np.nanmax(np.concatenate([oc, nc, [1.0]])))
    bins = np.linspace(0, top, 40)
    axes[0].hist(oc, bins, alpha=0.6, label="offline")
    axes[0].hist(nc, bins, alpha=0.6, label="online")
    axes[0].set_title("felt cost C_r of the samples")
    axes[0].legend()
    truth = np.where(np.isinf(case.truth_level), 1.0, case.truth_level)
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-0.015, 0.015, truth.size)
    for m in names:
        pred = np.where(case.pred_lethal[m], 1.0, case.pred[m])
        axes[1].scatter(truth + jitter, pred, label=labels[m], s=14, alpha=0.7)
    axes[1].plot([0, 1], [0, 1], "k:", lw=0.8)
    axes[1].set_xlabel("true felt cost (probe), class scale; 1 = lethal")
    axes[1].set_ylabel("costmap cost; 1 = lethal")
    axes[1].set_title("costmaps against the truth at the scored places")
    axes[1].legend()
    images.append(save_figure(fig, out / "truth.png"))
    return images
