"""Tiny real bags of the synthetic robot stream (tests/pipeline/stream.py): a robot driving
+x over rough stripes, its scans in the odom frame. Fast to write, no simulator, and ARTE
makes samples from them."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from arte.core import ImuBatch, PointCloud, Pose
from arte.io.bags import DEFAULT_TOPICS, BagWriter
from arte.mapping import GridMapConfig
from arte.pipeline import ArteConfig
from tests.pipeline.stream import stream

POINTS, IMU, ODOM = DEFAULT_TOPICS["points"], DEFAULT_TOPICS["imu"], DEFAULT_TOPICS["odom"]
T0 = 1000.0
CONFIG = ArteConfig(method="mean", map=GridMapConfig(size_m=6.0))

Edit = Callable[[int, Pose], Pose | None]


def write_stream_bag(
    path: Path,
    seconds: float = 8.0,
    pose_edit: Edit | None = None,
    imu_every: int = 1,
    nan_scans: bool = False,
    offset: Callable[[float], float] | None = None,
    duplicate_every: int = 0,
) -> Path:
    """A bag of `seconds` of the stream: `pose_edit(k, pose)` may change or drop (None) the
    k-th odometry pose; only every `imu_every`-th IMU sample is kept; `nan_scans` writes every
    scan's points as NaN; `offset(t)` moves the odometry and the scans along x from the
    stream's time t on (a relocalisation: the odom frame jumped); every `duplicate_every`-th
    scan is written twice (the same message: a driver that republished it)."""
    k = 0
    with BagWriter(path) as bag:
        chunks = stream(seconds) if offset is None else stream(seconds, offset=offset)
        for n, c in enumerate(chunks):
            for p in c.poses:
                p = Pose(p.position, p.orientation, p.stamp_s + T0)
                q = pose_edit(k, p) if pose_edit is not None else p
                k += 1
                if q is not None:
                    bag.write_odometry(ODOM, q)
            imu = c.imu
            keep = np.arange(len(imu)) % imu_every == 0
            bag.write_imu(
                IMU,
                ImuBatch(
                    imu.stamps_s[keep] + T0,
                    imu.linear_acceleration[keep],
                    imu.angular_velocity[keep],
                ),
            )
            pts = c.scan.points
            if nan_scans:
                pts = np.full_like(pts, np.nan)
            cloud = PointCloud(pts, "odom", c.scan.stamp_s + T0)
            bag.write_pointcloud(POINTS, cloud)
            if duplicate_every and n % duplicate_every == duplicate_every - 1:
                bag.write_pointcloud(POINTS, cloud)
    return path
