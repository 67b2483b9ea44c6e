"""The simulator's outputs are bit-identical to those of the code before the split into physics,
sensors and tasks (issue 9): same physics, same random draws in the same order per stream.

The digests were computed from the original, unsplit `SimWorld` (commit 7678cc3). A change of
a digest means the simulator's behaviour changed: if that is intended, say so in the commit and
record the new digests.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from arte.core.types import Pose
from arte.sim import LidarConfig, SimWorld, make_world

pytestmark = pytest.mark.sim


class _Digest:
    """One sha256 per output kind."""

    def __init__(self) -> None:
        self.h = {k: hashlib.sha256() for k in ("imu", "scan", "odom", "truth", "end")}

    def add(self, kind: str, *arrays: object) -> None:
        for a in arrays:
            self.h[kind].update(np.ascontiguousarray(np.asarray(a)).tobytes())

    def pose(self, kind: str, p: Pose | None) -> None:
        if p is not None:
            self.add(kind, np.array([*p.position, *p.orientation, p.stamp_s], np.float64))

    def hexdigests(self) -> dict[str, str]:
        return {k: v.hexdigest()[:16] for k, v in self.h.items()}


def _command(k: int) -> tuple[float, float]:
    """A weave with a turn in place and a clipped command (|v| > 1 m/s)."""
    if 60 <= k < 75:
        return 0.0, 1.0
    if k == 120:
        return 1.5, 0.0
    return 0.8, 0.6 * math.sin(k / 7)


def _drive(world: SimWorld, steps: int, dig: _Digest, k0: int = 0) -> None:
    for k in range(k0, k0 + steps):
        out = world.step(_command(k))
        dig.add("imu", out.imu.stamps_s, out.imu.linear_acceleration, out.imu.angular_velocity)
        if out.scan is not None:
            dig.add("scan", out.scan.points, np.float64(out.scan.stamp_s), world.last_scan_labels)
            dig.pose("scan", world.last_lidar_pose)
        for p in out.odom_poses:
            dig.pose("odom", p)
        dig.pose("odom", out.odom)
        dig.pose("odom", world.odom_to_world())
        dig.pose("truth", out.true_pose)
        dig.pose("truth", world.pose)
        dig.add("truth", np.float64(out.time_s), np.float64(world.time_s))
        dig.add("end", np.array([out.done]), np.frombuffer(str(out.reason).encode(), np.uint8))
        if out.done:
            break


def fingerprint() -> dict[str, str]:
    """Digests of a drive in env2 (vegetation forces, numba caster) with a reset and a fork, and
    of a few scans of the same terrain with the MuJoCo caster."""
    dig = _Digest()
    world = make_world("env2", "online", seed=7)
    _drive(world, 150, dig)
    dig.pose("odom", world.odom_origin)
    world.reset(start=(-10.0, 9.0, 0.3))
    dig.pose("odom", world.odom_origin)
    _drive(world, 50, dig, k0=150)
    copy = world.fork(seed=8)
    _drive(copy, 30, dig)
    config = dataclasses.replace(world.config, lidar=LidarConfig(caster="mujoco"))
    mj = SimWorld(world.terrain, (-12.0, -9.0, 0.0), world.goal, config, 1, built=world.built_model)
    _drive(mj, 6, dig)
    stats = [dataclasses.astuple(w.stats) for w in (world, copy, mj)]
    dig.add("end", np.array(stats, np.float64))
    return dig.hexdigests()


# From the original SimWorld (commit 7678cc3), on this machine class (x86-64, MuJoCo 4.0.1).
EXPECTED = {
    "imu": "e85d43967b46a6b6",
    "scan": "a51012c1a5c2551f",
    "odom": "c301fdde1591ab03",
    "truth": "0af99f37bf779179",
    "end": "274437bb33e2a418",
}


def test_outputs_bit_identical_to_the_unsplit_simulator() -> None:
    assert fingerprint() == EXPECTED


if __name__ == "__main__":
    print(fingerprint())
