"""`arte bench pointcloud`: PointCloud2 decoding, ours against sensor_msgs.point_cloud2."""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

from arte.bench.timing import time_runs
from arte.core.errors import DependencyError
from arte.io.pointcloud2 import encode_points, read_xyz

_DEBIAN = "/usr/lib/python3/dist-packages"


def _sensor_msgs() -> tuple[Any, Any, Any]:
    """The reference decoder and the rospy message classes, from Debian's packages."""
    if _DEBIAN not in sys.path:
        sys.path.append(_DEBIAN)
    try:
        from sensor_msgs import point_cloud2
        from sensor_msgs.msg import PointCloud2, PointField
    except ImportError as e:
        raise DependencyError(
            f"the reference decoder sensor_msgs.point_cloud2 is missing ({e}): "
            "apt-get install python3-sensor-msgs"
        ) from None
    return point_cloud2, PointCloud2, PointField


def lidar_scan(height: int = 16, width: int = 1024, seed: int = 0) -> Any:
    """An organised scan like an Ouster/Velodyne driver's: x, y, z, intensity (float32), ring
    (uint16), time (float32); 10 % of the returns missing (NaN), as a rospy PointCloud2."""
    _, cloud_t, field_t = _sensor_msgs()
    rng = np.random.default_rng(seed)
    n = height * width
    az = np.tile(np.linspace(-np.pi, np.pi, width, endpoint=False), height)
    el = np.repeat(np.linspace(-0.26, 0.26, height), width)
    r = rng.uniform(1.0, 40.0, n)
    pts = np.stack(
        [r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], axis=1
    ).astype(np.float32)
    pts[rng.random(n) < 0.1] = np.nan
    extra: dict[str, np.ndarray] = {
        "intensity": rng.uniform(0, 255, n).astype(np.float32),
        "ring": np.repeat(np.arange(height, dtype=np.uint16), width),
        "time": np.tile(np.linspace(0.0, 0.1, width, dtype=np.float32), height),
    }
    lay = encode_points(pts, extra, height=height)
    return lay.message(cloud_t, field_t)


def run(repeats: int = 20) -> dict[str, float | int]:
    """Median ms of decoding one 16 x 1024 scan to (N, 3) float32: `read_xyz` against
    `sensor_msgs.point_cloud2.read_points(..., skip_nans=True)` turned into an array, on the
    same rospy message in the same run."""
    point_cloud2, _, _ = _sensor_msgs()
    msg = lidar_scan()

    def reference() -> np.ndarray:
        pts = point_cloud2.read_points(msg, field_names=("x", "y", "z"), skip_nans=True)
        return np.array(list(pts), dtype=np.float32).reshape(-1, 3)

    ours_pts, ref_pts = read_xyz(msg), reference()
    ours_s = time_runs(lambda: read_xyz(msg), max(repeats, 1))
    ref_s = time_runs(reference, max(repeats, 1))
    ours_ms = float(np.median(ours_s)) * 1e3
    ref_ms = float(np.median(ref_s)) * 1e3
    return {
        "height": int(msg.height),
        "width": int(msg.width),
        "point_step": int(msg.point_step),
        "repeats": repeats,
        "ours_points": len(ours_pts),
        "reference_points": len(ref_pts),
        "same_points": int(np.array_equal(ours_pts, ref_pts)),
        "ours_ms": ours_ms,
        "reference_ms": ref_ms,
        "ratio": ref_ms / ours_ms,
        "cpu_count": os.cpu_count() or 1,
    }
