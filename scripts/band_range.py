"""The road's contrast with each band on Table II's maps, by the range each cell was seen from
(issue 29): does the costmap keep, for ground seen from afar, the contrast the model has?

For every run of a Table II folder (its `maps/<key>.npz`: the final model's costmap over
everything seen, the planner's global costmap, the driven odometry path): each band's known,
non-lethal cells (`routes.BAND_RECTS`, by the world position through the run's odom -> world
transform) are grouped by the nearest the robot came to them (from the driven path: the range
the cell was best seen from), and the band's mean cost per range group is printed, with the road
minus each band, per method (mean over the runs).

    python scripts/band_range.py results/table2 env1
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from arte.core.costmap import read_costmap
from arte.core.types import Pose
from arte.experiments.table2.routes import BAND_RECTS

RANGES = ((0.0, 3.0), (3.0, 6.0), (6.0, 10.0), (10.0, np.inf))


def band_by_range(z: np.lib.npyio.NpzFile, which: str) -> dict[str, dict[str, float]]:
    cm = read_costmap(z, which)
    x, y, yaw = (float(v) for v in z["odom_to_world"])
    o2w = Pose.from_xyz_rpy(x, y, 0.0, yaw_rad=yaw)
    gx, gy = cm.spec.cell_centers()
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    w = o2w.transform_points(np.column_stack([pts, np.zeros(len(pts))]))
    dist = cKDTree(np.asarray(z["odom_xy"])).query(pts)[0]
    ok = (~cm.unknown & ~cm.lethal).ravel()
    cost = cm.cost.ravel()
    out: dict[str, dict[str, float]] = {}
    for band, (x0, y0, x1, y1) in BAND_RECTS.items():
        inb = ok & (w[:, 0] >= x0) & (w[:, 0] <= x1) & (w[:, 1] >= y0) & (w[:, 1] <= y1)
        cells = {}
        for lo, hi in RANGES:
            m = inb & (dist >= lo) & (dist < hi)
            if m.sum() >= 20:
                cells[f"{lo:g}-{hi:g}"] = float(cost[m].mean())
        out[band] = cells
    return out


def _cells(acc: dict, cell: tuple[str, str, str], ranges: list[str], fmt) -> list[str]:
    """One table row's cells: `fmt` of each range group's values, "–" where there are none."""
    return [fmt(v) if (v := acc.get((*cell, r), [])) else "–" for r in ranges]


def main(folder: str, env: str) -> None:
    root = Path(folder)
    acc: dict[tuple[str, str, str, str], list[float]] = defaultdict(list)
    for rec_path in sorted((root / "runs").glob(f"{env}-*.json")):
        rec = json.loads(rec_path.read_text())
        if not rec.get("maps") or not (root / rec["maps"]).is_file():
            continue
        with np.load(root / rec["maps"]) as z:
            for which in ("final", "planner"):
                for band, cells in band_by_range(z, which).items():
                    for rng, v in cells.items():
                        acc[(rec["method"], which, band, rng)].append(v)
    methods = sorted({k[0] for k in acc})
    ranges = [f"{lo:g}-{hi:g}" for lo, hi in RANGES]
    print(f"# {env}: band mean cost by the nearest range the robot came to the cell ({folder})\n")
    for which in ("planner", "final"):
        print(f"## {which} costmap\n")
        print("| method | band | " + " | ".join(f"{r} m" for r in ranges) + " |")
        print("|---|---|" + "---|" * len(ranges))
        for m in methods:
            for band in BAND_RECTS:
                cells = _cells(
                    acc, (m, which, band), ranges, lambda v: f"{np.mean(v):.2f} (n={len(v)})"
                )
                print(f"| {m} | {band} | " + " | ".join(cells) + " |")
        print()
        print("Road (all ranges pooled per run: the mean of its range groups) minus each band, by")
        print("range:\n")
        print("| method | band | " + " | ".join(f"{r} m" for r in ranges) + " |")
        print("|---|---|" + "---|" * len(ranges))
        for m in methods:
            road = [np.mean(acc.get((m, which, "direct", r), [np.nan])) for r in ranges]
            road_all = np.nanmean(road)
            for band in BAND_RECTS:
                if band == "direct":
                    continue
                cells = _cells(
                    acc, (m, which, band), ranges, lambda v, ra=road_all: f"{ra - np.mean(v):+.2f}"
                )
                print(f"| {m} | road − {band} | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/table2",
         sys.argv[2] if len(sys.argv) > 2 else "env1")  # fmt: skip
