"""The loop feeds the constraint evidence: each scan's LiDAR origin (its rays) and the robot's
footprint (where the body stands is traversable)."""

from __future__ import annotations

import math

import numpy as np

from arte.core import PointCloud, Pose
from arte.pipeline import Arte, ArteConfig


def _ground(rng: np.random.Generator) -> PointCloud:
    r = rng.uniform(1.0, 9.0, 20000)
    a = rng.uniform(-np.pi, np.pi, 20000)
    pts = np.stack([r * np.cos(a), r * np.sin(a), np.full_like(r, -0.6)], 1)
    return PointCloud(pts.astype(np.float32), "lidar", 0.0)


def test_the_loop_places_rays_at_the_lidar_and_marks_the_footprint() -> None:
    arte = Arte(ArteConfig(method="mean"))
    base = Pose.from_xyz_rpy(2.0, -1.0, 0.165, yaw_rad=math.radians(30.0))
    arte.process(pose=base, scan=_ground(np.random.default_rng(0)))
    want = base.transform_points(np.array([arte.robot.lidar_extrinsic.position]))[0]
    assert arte.last_scan_origin is not None
    assert np.allclose(arte.last_scan_origin, want, atol=1e-5)
    gmap = arte.map
    assert gmap is not None and gmap.rays_walked > 1000
    lay = gmap.layers()
    cx, cy = gmap.spec.cell_centers()
    # body frame coordinates of every cell centre
    dx, dy = cx - 2.0, cy + 1.0
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    u, v = dx * c + dy * s, -dx * s + dy * c
    body = (np.abs(u) < arte.robot.length_m / 2 - 0.03) & (
        np.abs(v) < arte.robot.width_m / 2 - 0.03
    )
    outside = (np.abs(u) > arte.robot.length_m / 2 + 0.03) | (
        np.abs(v) > arte.robot.width_m / 2 + 0.03
    )
    assert lay.traversed[body].all()
    assert not lay.traversed[outside].any()
    # a scan already in the odometry frame has no single origin: no rays
    walked = gmap.rays_walked
    placed = arte.last_scan_map
    assert placed is not None
    arte.process(pose=base, scan=PointCloud(placed.points, "odom", 0.0))
    assert arte.last_scan_origin is None and gmap.rays_walked == walked
