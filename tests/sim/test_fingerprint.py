"""The simulator's outputs stay what the code before the split into physics, sensors and tasks
(issue 9) gave: same physics, same random draws in the same order per stream.

Two checks, because bit-identity holds on one machine but not across CPUs (vectorised float
reductions round differently on AVX2 and AVX-512; the odometry's digest differed between an
Intel and an AMD machine while IMU, scans and true poses matched):

- on this machine, two drives from the same seeds give bit-identical outputs (digests of every
  array, compared with each other in the same process, never with a recorded digest);
- on any x86-64 machine, a summary of the drive matches the one recorded from the original,
  unsplit `SimWorld` (commit 7678cc3) within a tolerance stated per quantity (`TOLERANCE`), far
  below what a changed draw order, force or noise model would move.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from arte.core.types import Pose
from arte.sim import LidarConfig, SimWorld

pytestmark = pytest.mark.sim


class _Digest:
    """One sha256 per output kind, and every array kept for the portable summary."""

    def __init__(self) -> None:
        self.h = {k: hashlib.sha256() for k in ("imu", "scan", "odom", "truth", "end")}
        self.imu: list[np.ndarray] = []
        self.points: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self.poses: dict[str, list[np.ndarray]] = {"scan": [], "odom": [], "truth": []}
        self.ends: list[str] = []

    def add(self, kind: str, *arrays: object) -> None:
        for a in arrays:
            self.h[kind].update(np.ascontiguousarray(np.asarray(a)).tobytes())

    def pose(self, kind: str, p: Pose | None) -> None:
        if p is not None:
            v = np.array([*p.position, *p.orientation, p.stamp_s], np.float64)
            self.add(kind, v)
            self.poses[kind].append(v)

    def hexdigests(self) -> dict[str, str]:
        return {k: v.hexdigest()[:16] for k, v in self.h.items()}

    def summary(self) -> dict[str, float]:
        """Numbers that a CPU's rounding moves by far less than `TOLERANCE`."""
        imu = np.concatenate(self.imu)  # (N, 6): linear acceleration, angular velocity
        pts = np.concatenate(self.points)
        lab = np.concatenate(self.labels)
        out: dict[str, float] = {"imu_n": float(len(imu)), "scan_points": float(len(pts))}
        for i, name in enumerate(("ax", "ay", "az", "wx", "wy", "wz")):
            out[f"imu_mean_{name}"] = float(imu[:, i].mean())
            out[f"imu_std_{name}"] = float(imu[:, i].std())
        for i, name in enumerate("xyz"):
            out[f"scan_mean_{name}"] = float(pts[:, i].mean())
        out["scan_labelled_fraction"] = float(np.mean(lab > 0))
        for kind, vs in self.poses.items():
            a = np.array(vs)
            out[f"{kind}_n"] = float(len(a))
            for i, name in enumerate("xyz"):
                out[f"{kind}_mean_{name}"] = float(a[:, i].mean())
                out[f"{kind}_last_{name}"] = float(a[-1, i])
        out["episodes_done"] = float(sum(1 for e in self.ends if e != "None"))
        return out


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
        dig.imu.append(
            np.hstack([out.imu.linear_acceleration, out.imu.angular_velocity]).astype(np.float64)
        )
        if out.scan is not None:
            dig.add("scan", out.scan.points, np.float64(out.scan.stamp_s), world.last_scan_labels)
            dig.points.append(np.asarray(out.scan.points, np.float64))
            dig.labels.append(np.asarray(world.last_scan_labels).reshape(-1))
            dig.pose("scan", world.last_lidar_pose)
        for p in out.odom_poses:
            dig.pose("odom", p)
        dig.pose("odom", out.odom)
        dig.pose("odom", world.odom_to_world())
        dig.pose("truth", out.true_pose)
        dig.pose("truth", world.pose)
        dig.add("truth", np.float64(out.time_s), np.float64(world.time_s))
        dig.add("end", np.array([out.done]), np.frombuffer(str(out.reason).encode(), np.uint8))
        dig.ends.append(str(out.reason) if out.done else "None")
        if out.done:
            break


def legacy_env2_online(seed: int) -> SimWorld:
    """env2's online world as it was when the digests were recorded (before issue 30 redesigned
    the environments), built from the registry's unchanged types: the fingerprint checks the
    simulator, not the environments' design."""
    from arte.sim import envs as E
    from arte.sim.config import SimConfig
    from arte.sim.tasks import task_by_name
    from arte.sim.terrain import Patch, RockField, generate_terrain

    coarse = dataclasses.replace(
        E.COARSE, timeconst_s=0.05, solimp_width_m=0.02, micro_roughness_m=0.004,
        cobble_fill=0.75,
    )  # fmt: skip
    soft = dataclasses.replace(E.SOFT, timeconst_s=0.07, micro_roughness_m=0.025)
    bush = dataclasses.replace(E.BUSH, vibration_npm2=300.0, drag_nspm3=140.0)
    params = E._base(
        hill_amplitude_m=0.4,
        bump_amplitude_m=0.03,
        base_ground="firm",
        grounds=(E.FIRM, coarse, soft),
        vegetations=(E.GRASS, bush),
        patches=(
            Patch(E._WORLD, vegetation="bush", coverage=0.35, blob_radius_m=1.5),
            Patch(E._WORLD, vegetation="grass", coverage=0.2, blob_radius_m=1.5),
            Patch(E._CENTER, ground="coarse", vegetation=""),
            Patch(E._NORTH, ground="firm", vegetation="grass", coverage=0.5),
            Patch(E._SOUTH, ground="soft", vegetation="grass", coverage=0.7),
            *E._clear_pads(),
        ),
        rock_fields=(RockField(E._WORLD, 50), E._trail_stones(80)),
    )
    return SimWorld(
        generate_terrain(params, seed), E._START, E._GOAL, SimConfig(), seed,
        name="env2/online", routes=dict(E._ROUTES), task=task_by_name("goal"),
    )  # fmt: skip


def drive() -> _Digest:
    """A drive in env2 (vegetation forces, numba caster) with a reset and a fork, and
    of a few scans of the same terrain with the MuJoCo caster."""
    dig = _Digest()
    world = legacy_env2_online(7)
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
    return dig


def fingerprint() -> dict[str, str]:
    return drive().hexdigests()


# Recorded with `python tests/sim/test_fingerprint.py` on an AMD EPYC (AVX2; MuJoCo 4.0.1), where
# the imu, scan, truth and end digests equal those the original, unsplit SimWorld (commit
# 7678cc3) gave on an Intel machine, and only the odometry's last bits differ. The scan's point
# count and labelled fraction were recorded again (AMD EPYC) when issue 30 drew canopies lower
# than 0.5 m as many smaller tufts (`arte.sim.terrain.tuft_shape`: this world's 0.25 m grass);
# every other quantity was unchanged by it (827483 points and 0.3085 labelled before).
EXPECTED: dict[str, float] = {
    "imu_n": 2360.0,
    "scan_points": 825905.0,
    "imu_mean_ax": 0.1599516886503483,
    "imu_std_ax": 3.341157359120369,
    "imu_mean_ay": 0.09699894432156046,
    "imu_std_ay": 1.7243121847474312,
    "imu_mean_az": 9.762834297139513,
    "imu_std_az": 2.249559481655138,
    "imu_mean_wx": -0.014176905355375542,
    "imu_std_wx": 0.2304980714189251,
    "imu_mean_wy": 0.0036725945591600884,
    "imu_std_wy": 0.25935136407023845,
    "imu_mean_wz": 0.08545506779717749,
    "imu_std_wz": 0.28612005485055975,
    "scan_mean_x": -14.262078060769348,
    "scan_mean_y": 2.1401346530256578,
    "scan_mean_z": 0.9950304051089939,
    "scan_labelled_fraction": 0.29716613896271366,
    "scan_n": 118.0,
    "scan_last_x": -11.784303331986779,
    "scan_last_y": -9.009931255207897,
    "scan_last_z": 0.6247266521910793,
    "odom_n": 1064.0,
    "odom_mean_x": -2.1816092833773033,
    "odom_last_x": -11.984107196172866,
    "odom_mean_y": 0.6354996356112936,
    "odom_last_y": -9.012994838400365,
    "odom_mean_z": 0.3473100030920483,
    "odom_last_z": -1.3877787807814457e-17,
    "truth_n": 472.0,
    "truth_mean_x": -14.308257975861146,
    "truth_last_x": -11.813721779650532,
    "truth_mean_y": 2.123575000648147,
    "truth_last_y": -9.003306345090298,
    "truth_mean_z": 0.44710286749952266,
    "truth_last_z": 0.06504981142319455,
    "episodes_done": 0.0,
}

# Absolute tolerance per quantity (prefix match). Last-bit differences between CPUs move these
# by less than 1e-9; a changed draw order or noise model moves them by 1e-3 or more.
TOLERANCE = {
    "imu_n": 0.0,
    "scan_points": 0.0,
    "imu_mean": 1e-6,
    "imu_std": 1e-6,
    "scan_mean": 1e-6,
    "scan_labelled": 1e-9,
    "scan_n": 0.0,
    "scan_last": 1e-6,
    "odom_n": 0.0,
    "odom_": 1e-6,
    "truth_n": 0.0,
    "truth_": 1e-6,
    "episodes_done": 0.0,
}


def _tolerance(name: str) -> float:
    """The tolerance of the longest matching prefix (a count is exact: 0)."""
    return TOLERANCE[max((k for k in TOLERANCE if name.startswith(k)), key=len)]


def test_same_seeds_give_bit_identical_outputs_on_this_machine() -> None:
    assert fingerprint() == fingerprint()


def test_outputs_match_the_unsplit_simulator_within_stated_tolerances() -> None:
    got = drive().summary()
    assert set(got) == set(EXPECTED)
    off = {
        k: (got[k], EXPECTED[k])
        for k in EXPECTED
        if not math.isclose(got[k], EXPECTED[k], rel_tol=0.0, abs_tol=_tolerance(k))
    }
    assert not off, f"outside tolerance (got, expected): {off}"


if __name__ == "__main__":
    print(fingerprint())
    print(drive().summary())
