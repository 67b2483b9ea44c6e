"""A synthetic robot stream for the loop: poses (50 Hz), IMU (400 Hz) and scans (10 Hz) of a
robot driving along +x over flat ground with rough stripes (the IMU shakes on them)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from arte.core import ImuBatch, PointCloud, Pose

SPEED = 1.0
STRIPE_M = 2.0


def rough(x: np.ndarray) -> np.ndarray:
    """1 on the rough stripes (every other 2 m), 0 elsewhere."""
    return (np.floor(np.asarray(x) / STRIPE_M) % 2 == 1).astype(float)


class Cycle(NamedTuple):
    poses: list[Pose]
    imu: ImuBatch
    scan: PointCloud
    true_t: float  # the robot's own time (stamps may be shifted by the clock)


def stream(
    seconds: float,
    clock: Callable[[float], float] = lambda t: t,
    offset: Callable[[float], float] = lambda t: 0.0,
    seed: int = 0,
) -> Iterator[Cycle]:
    """One cycle per 0.1 s. `clock(t)` maps true time to the stamps; `offset(t)` is added to
    the odometry's x (a pose jump) and to the scan's points (they are in the odom frame)."""
    rng = np.random.default_rng(seed)
    t = 0.0
    while t < seconds - 1e-9:
        ts = t + np.arange(1, 41) / 400.0
        x = SPEED * ts
        amp = 0.3 + 3.0 * rough(x)
        acc = np.zeros((40, 3), np.float32)
        acc[:, 2] = 9.81 + amp * np.sin(2 * math.pi * 9 * ts) + rng.normal(0, 0.05, 40)
        gyro = rng.normal(0, 0.01, (40, 3)).astype(np.float32)
        gyro[:, 0] += (0.2 * amp * np.sin(2 * math.pi * 7 * ts)).astype(np.float32)
        stamps = np.array([clock(v) for v in ts])
        imu = ImuBatch(stamps, acc, gyro)
        poses = []
        for k in range(1, 6):
            tp = t + k / 50.0
            poses.append(Pose.from_xyz_rpy(SPEED * tp + offset(tp), 0.0, 0.0, stamp_s=clock(tp)))
        t += 0.1
        # ground seen around the robot, in the odom frame: the rough stripes have 3 cm bumps
        n = 2500
        px = SPEED * t + rng.uniform(-3.0, 3.0, n)
        py = rng.uniform(-3.0, 3.0, n)
        pz = 0.03 * rough(px) * rng.uniform(0, 1, n) - 0.0
        pts = np.stack([px + offset(t), py, pz], -1).astype(np.float32)
        yield Cycle(poses, imu, PointCloud(pts, "odom", clock(t)), t)
