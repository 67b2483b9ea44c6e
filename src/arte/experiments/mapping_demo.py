"""The mapping demo: scan a synthetic terrain along a short drive, build the grid map, draw it."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_json
from arte.core.types import Pose
from arte.costmap import Costmap
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield
from arte.viz import plot_layer, plot_panels

SENSOR_HEIGHT_M = 0.7


@dataclass(frozen=True, slots=True)
class MappingDemoResult:
    """What the demo wrote and measured."""

    out_dir: Path
    images: tuple[Path, ...]
    scans: int
    points: int
    known_fraction: float
    lethal_cells: int


def run_mapping_demo(
    out_dir: str | Path,
    scans: int = 8,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> MappingDemoResult:
    """Drive a straight line across `DemoTerrain`, scanning; write the layers as PNG under out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    terrain = DemoTerrain(seed)
    cfg = GridMapConfig()
    rng = np.random.default_rng(seed)
    lidar = LidarModel()
    track: list[tuple[float, float]] = []
    gmap: GridMap | None = None
    total = 0
    for k in range(scans):
        x = -3.0 + 6.0 * k / max(scans - 1, 1)
        y = 0.5 * math.sin(0.5 * x)
        ground = float(terrain(np.array([x]), np.array([y]))[0])
        pose = Pose.from_xyz_rpy(x, y, ground + SENSOR_HEIGHT_M, yaw_rad=0.2, stamp_s=0.1 * k)
        if gmap is None:
            gmap = GridMap(cfg, center_xy=(x, y), robot_z=ground)
        gmap.move_to((x, y, ground))
        pts = scan_heightfield(terrain, pose, lidar, rng)
        total += gmap.insert(pts)
        track.append((x, y))
        if progress:
            progress(k + 1, scans)
    assert gmap is not None  # scans >= 1 is checked by the CLI
    lay = gmap.layers()
    cn = gmap.nature_cost(lay)
    lethal = gmap.constraint_mask(lay)
    spec = lay.spec
    mean_cost = cn.mean(axis=0)
    costmap = Costmap(
        spec,
        mean_cost.astype(np.float32),
        np.where(lay.known, 0.0, 1.0).astype(np.float32),
        lethal,
        ~lay.known,
    )
    images = [
        plot_layer(
            lay.elevation,
            spec,
            "elevation (mean z)",
            out / "elevation.png",
            "terrain",
            "m",
            path_xy=track,
        ),
        plot_layer(
            np.degrees(lay.slope),
            spec,
            "slope (PCA normal, 3x3)",
            out / "slope.png",
            "magma",
            "deg",
            0,
            45,
        ),
        plot_layer(
            lay.roughness * 100,
            spec,
            "roughness (std z in cell)",
            out / "roughness.png",
            "magma",
            "cm",
            0,
            5,
        ),
        plot_layer(
            lay.height, spec, "height above local ground", out / "height.png", "magma", "m", 0, 0.5
        ),
        plot_layer(
            np.log10(np.maximum(lay.count, 1)),
            spec,
            "points per cell",
            out / "count.png",
            "cividis",
            "log10 n",
        ),
        plot_layer(
            np.where(lay.known, mean_cost, np.nan),
            spec,
            "Mean costmap + constraint map (violet)",
            out / "costmap_mean.png",
            "jet",
            "cost",
            0,
            1,
            overlay=lethal,
            path_xy=track,
        ),
    ]
    rgb = np.transpose(cn, (1, 2, 0)).copy()
    rgb[~lay.known] = 0.82
    images.append(
        plot_panels(
            [
                (
                    "C_n height",
                    np.where(lay.known, cn[0], np.nan),
                    {"cmap": "magma", "vmin": 0, "vmax": 1},
                ),
                (
                    "C_n slope",
                    np.where(lay.known, cn[1], np.nan),
                    {"cmap": "magma", "vmin": 0, "vmax": 1},
                ),
                (
                    "C_n roughness",
                    np.where(lay.known, cn[2], np.nan),
                    {"cmap": "magma", "vmin": 0, "vmax": 1},
                ),
                ("C_n as RGB", rgb, {}),
            ],
            spec,
            out / "nature_cost.png",
            "Nature cost C_n (paper Fig. 2)",
            ncols=4,
        )
    )
    known_fraction = float(lay.known.mean())
    summary = {
        "scans": scans,
        "points_inserted": total,
        "insert_stats": {
            k: getattr(gmap.stats, k)
            for k in ("received", "inserted", "nonfinite", "outside", "out_of_band")
        },
        "known_fraction": known_fraction,
        "lethal_cells": int(lethal.sum()),
        "occupancy_histogram": np.bincount(
            costmap.to_occupancy().ravel().astype(np.int16) + 1, minlength=102
        ).tolist(),
    }
    atomic_write_json(out / "summary.json", summary, indent=2)
    return MappingDemoResult(out, tuple(images), scans, total, known_fraction, int(lethal.sum()))
