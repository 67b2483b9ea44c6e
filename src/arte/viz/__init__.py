"""Pictures of maps and costmaps (matplotlib, Agg backend, PNG files written atomically)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from arte.core.io import atomic_write_bytes
from arte.core.types import GridSpec


def save_figure(fig: matplotlib.figure.Figure, path: str | Path, dpi: int = 110) -> Path:
    """Render `fig` to PNG at `path` atomically and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _extent(spec: GridSpec) -> tuple[float, float, float, float]:
    x0, y0 = spec.origin_xy
    w, h = spec.size_m
    return (x0, x0 + w, y0, y0 + h)


def plot_layer(
    layer: np.ndarray,
    spec: GridSpec,
    title: str,
    path: str | Path,
    cmap: str = "viridis",
    unit: str = "",
    vmin: float | None = None,
    vmax: float | None = None,
    overlay: np.ndarray | None = None,
    path_xy: Sequence[tuple[float, float]] | None = None,
) -> Path:
    """Draw one (H, W) layer in world coordinates (NaN drawn grey) and save it as PNG.

    `overlay`: an optional bool mask drawn violet on top (the constraint map, as in the paper's
    Fig. 5); `path_xy`: an optional polyline of the robot's positions.
    """
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    cm = plt.get_cmap(cmap).with_extremes(bad="#d0d0d0")
    im = ax.imshow(
        np.ma.masked_invalid(layer),
        origin="lower",
        extent=_extent(spec),
        cmap=cm,
        vmin=vmin,
        vmax=vmax,
        interpolation="nearest",
    )
    if overlay is not None and overlay.any():
        rgba = np.zeros((*overlay.shape, 4), np.float32)
        rgba[overlay] = (0.56, 0.0, 1.0, 1.0)
        ax.imshow(rgba, origin="lower", extent=_extent(spec), interpolation="nearest")
    if path_xy:
        xy = np.asarray(path_xy)
        ax.plot(xy[:, 0], xy[:, 1], "w-", lw=1.5)
        ax.plot(xy[-1, 0], xy[-1, 1], "wo", ms=5)
    ax.set_title(title)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    fig.colorbar(im, ax=ax, label=unit, shrink=0.85)
    return save_figure(fig, path)


def plot_panels(
    panels: Sequence[tuple[str, np.ndarray, dict[str, object]]],
    spec: GridSpec,
    path: str | Path,
    suptitle: str = "",
    ncols: int = 3,
) -> Path:
    """Several (H, W) layers side by side; each panel is (title, array, imshow keyword arguments)."""
    nrows = (len(panels) + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.8 * nrows), squeeze=False)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    for ax, (title, arr, kw) in zip(axes.ravel(), panels, strict=False):
        kwargs = dict(kw)
        cmap = plt.get_cmap(str(kwargs.pop("cmap", "viridis"))).with_extremes(bad="#d0d0d0")
        data = arr if arr.ndim == 3 else np.ma.masked_invalid(arr)
        im = ax.imshow(
            data, origin="lower", extent=_extent(spec), cmap=cmap, interpolation="nearest", **kwargs
        )
        ax.set_title(title)
        if arr.ndim == 2:
            fig.colorbar(im, ax=ax, shrink=0.8)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save_figure(fig, path)
