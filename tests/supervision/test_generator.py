"""The sample generator on synthetic streams (these IMU streams are test fixtures, not a
simulator: the simulator's IMU comes out of MuJoCo's physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core import GridSpec, ImuBatch, Pose
from arte.supervision import MapSnapshot, SampleGenerator, SupervisionConfig

SPEC = GridSpec(0.05, (400, 400), (-10.0, -10.0))
IMU_HZ = 200.0


def bump_amplitude(x: np.ndarray) -> np.ndarray:
    """Vertical vibration amplitude of the ground: rough for x > 2 m."""
    return np.where(x > 2.0, 3.0, 0.3)


def make_cn() -> tuple[np.ndarray, np.ndarray]:
    gx, _ = SPEC.cell_centers()
    cn = np.zeros((3, 400, 400), np.float32)
    cn[2] = np.where(gx > 2.0, 0.9, 0.1)
    return cn, np.ones((400, 400), bool)


def drive(
    gen: SampleGenerator,
    speed_of_t,  # type: ignore[no-untyped-def]
    t_end: float,
    imu_ok=lambda t: True,  # type: ignore[no-untyped-def]
    pose_hz: float = 50.0,
) -> list:  # type: ignore[type-arg]
    """Drive along +x at speed(t); feed poses, IMU and snapshots; return all samples."""
    cn, known = make_cn()
    samples = []
    x = -6.0
    t = 0.0
    dt = 1.0 / IMU_HZ
    rng = np.random.default_rng(0)
    buf_t, buf_a = [], []
    step = 0
    while t < t_end:
        x += speed_of_t(t) * dt
        t += dt
        step += 1
        if imu_ok(t):
            amp = float(bump_amplitude(np.array([x]))[0])
            buf_t.append(t)
            buf_a.append(
                [0.0, 0.0, 9.81 + amp * math.sin(2 * math.pi * 7 * t) + rng.normal(0, 0.01)]
            )
        if step % int(IMU_HZ / pose_hz) == 0:
            gen.add_pose(Pose.from_xyz_rpy(x, 0.0, 0.0, stamp_s=t))
            if buf_t:
                a = np.asarray(buf_a, np.float32)
                gen.add_imu(ImuBatch(np.asarray(buf_t), a, np.zeros_like(a)))
                buf_t, buf_a = [], []
        if step % int(IMU_HZ / 10) == 0 and gen.wants_snapshot((x, 0.0)):
            gen.add_snapshot(MapSnapshot(cn, known, SPEC, (x, 0.0), t))
        samples += gen.poll()
    return samples


def test_constant_speed_drive_yields_spaced_samples_with_higher_cost_on_rough_ground() -> None:
    gen = SampleGenerator()
    samples = drive(gen, lambda t: 0.8, 14.0)
    xs = np.array([s.x for s in samples])
    assert len(samples) > 30
    assert np.allclose(np.diff(xs), 0.25, atol=0.02)
    rough = np.array([s.cost for s in samples if s.x > 2.6])
    smooth = np.array([s.cost for s in samples if s.x < 1.4])
    assert rough.size > 5 and smooth.size > 5
    assert rough.min() > 5 * smooth.max()
    # The patch shows the rough ground (C_n roughness channel) where the cost is high.
    assert all(s.patch[2].mean() > 0.8 for s in samples if s.x > 2.6)
    assert all(s.speed_mps == pytest.approx(0.8, rel=0.05) for s in samples)
    assert gen.stats["drop_no_map"] <= 6  # only at the very start, before 1 m of history


def test_standing_still_and_start_stop_are_dropped() -> None:
    def speed(t: float) -> float:
        if t < 2.0:
            return 0.0
        if t < 4.0:
            return 0.4 * (t - 2.0)  # accelerating from rest
        if t < 8.0:
            return 0.8
        if t < 10.0:
            return 0.0  # stopped
        return 0.8

    gen = SampleGenerator()
    samples = drive(gen, speed, 14.0)
    assert gen.stats["drop_accelerating"] >= 2
    for s in samples:
        assert not (2.0 < s.stamp_s < 3.5)  # no sample while starting
    assert all(s.speed_mps > 0.5 for s in samples)
    # Standing still for 2 s creates no windows at all (distance does not grow).
    assert not any(7.9 < s.stamp_s < 10.1 for s in samples if s.speed_mps < 0.5)


def test_missing_imu_drops_windows_after_timeout() -> None:
    gen = SampleGenerator()
    samples = drive(gen, lambda t: 0.8, 12.0, imu_ok=lambda t: not (5.0 < t < 7.0))
    assert gen.stats["drop_imu_gap"] >= 5
    assert not any(5.0 < s.stamp_s < 7.0 for s in samples)
    assert any(s.stamp_s > 7.5 for s in samples)  # recovers after the gap


def test_late_imu_is_waited_for() -> None:
    """IMU arriving 1.5 s behind the poses (within imu_timeout_s) loses no window."""
    cfg = SupervisionConfig(imu_timeout_s=2.0)
    gen = SampleGenerator(cfg)
    cn, known = make_cn()
    ts = np.arange(1, 2401) / IMU_HZ  # 12 s
    xs = -6.0 + 0.8 * ts
    acc = np.zeros((ts.size, 3), np.float32)
    acc[:, 2] = 9.81 + 0.3 * np.sin(2 * np.pi * 7 * ts)
    lag = int(1.5 * IMU_HZ)
    samples = []
    for i in range(0, ts.size, 10):
        t, x = float(ts[i]), float(xs[i])
        gen.add_pose(Pose.from_xyz_rpy(x, 0.0, 0.0, stamp_s=t))
        if gen.wants_snapshot((x, 0.0)):
            gen.add_snapshot(MapSnapshot(cn, known, SPEC, (x, 0.0), t))
        j0, j1 = max(0, i - lag), max(0, i + 10 - lag)
        if j1 > j0:
            gen.add_imu(ImuBatch(ts[j0:j1], acc[j0:j1], np.zeros_like(acc[j0:j1])))
        samples += gen.poll()
    assert gen.stats["drop_imu_gap"] == 0
    assert len(samples) > 25


def test_duplicates_and_out_of_order_messages_are_tolerated() -> None:
    cn, known = make_cn()
    ts = np.arange(1, 1601) / IMU_HZ
    xs = -6.0 + 0.8 * ts
    acc = np.zeros((ts.size, 3), np.float32)
    acc[:, 2] = 9.81 + 0.3 * np.sin(2 * np.pi * 7 * ts)
    gyr = np.zeros_like(acc)

    def run(shuffle: bool) -> list:  # type: ignore[type-arg]
        gen = SampleGenerator()
        rng = np.random.default_rng(3)
        for i in range(0, ts.size, 4):  # the map stream in order: only poses and IMU are shuffled
            if gen.wants_snapshot((float(xs[i]), 0.0)):
                gen.add_snapshot(MapSnapshot(cn, known, SPEC, (float(xs[i]), 0.0), float(ts[i])))
        pose_idx = np.arange(0, ts.size, 4)
        chunks = np.array_split(np.arange(ts.size), 80)
        for k, (p0, p1) in enumerate(zip(pose_idx[:-1:5], pose_idx[5::5], strict=False)):
            block = list(range(p0, p1, 4))
            if shuffle:
                rng.shuffle(block)
                block.append(block[0])  # a duplicate
            for i in block:
                gen.add_pose(Pose.from_xyz_rpy(float(xs[i]), 0.0, 0.0, stamp_s=float(ts[i])))
            cs = [c for c in chunks if p0 <= c[0] < p1]
            if shuffle:
                cs = cs[::-1] + cs[:1]  # reversed batches and a duplicated one
            for c in cs:
                gen.add_imu(ImuBatch(ts[c], acc[c], gyr[c]))
            del k
        return gen.poll(), gen.stats

    a, _ = run(False)
    b, stats = run(True)
    assert stats["duplicate_pose"] > 0 and stats["duplicate_imu"] > 0
    assert len(a) == len(b) > 10
    assert np.allclose([s.cost for s in a], [s.cost for s in b])


def test_no_map_history_means_no_samples() -> None:
    gen = SampleGenerator()
    for i in range(400):
        t = i / 50.0
        gen.add_pose(Pose.from_xyz_rpy(0.8 * t, 0.0, 0.0, stamp_s=t))
    ts = np.arange(1, 1601) / IMU_HZ
    acc = np.tile(np.float32([0, 0, 9.81]), (ts.size, 1))
    gen.add_imu(ImuBatch(ts, acc, np.zeros_like(acc)))
    assert gen.poll() == []
    assert gen.stats["drop_no_map"] > 10


def test_patch_comes_from_before_the_robot_arrived() -> None:
    """No self-contamination: a snapshot taken while the robot stands on a place (its own body
    in the scan, the ground in its blind spot) is never the one a patch is cut from."""
    gen = SampleGenerator()
    clean, known = make_cn()
    ts = np.arange(1, 1601) / IMU_HZ
    xs = -6.0 + 0.8 * ts
    acc = np.zeros((ts.size, 3), np.float32)
    acc[:, 2] = 9.81
    for i in range(0, ts.size, 4):
        t, x = float(ts[i]), float(xs[i])
        gen.add_pose(Pose.from_xyz_rpy(x, 0.0, 0.0, stamp_s=t))
        if gen.wants_snapshot((x, 0.0)):
            dirty = clean.copy()
            rc = SPEC.world_to_index(np.array([[x, 0.0]]))[0]
            dirty[0, rc[0] - 10 : rc[0] + 11, rc[1] - 10 : rc[1] + 11] = 1.0  # the robot's body
            gen.add_snapshot(MapSnapshot(dirty, known, SPEC, (x, 0.0), t))
    gen.add_imu(ImuBatch(ts, acc, np.zeros_like(acc)))
    samples = gen.poll()
    assert len(samples) > 10
    assert max(float(s.patch[0].max()) for s in samples) == 0.0


def test_samples_carry_their_place_seen_from_range_before() -> None:
    gen = SampleGenerator()
    samples = drive(gen, lambda t: 0.8, 16.0)
    late = [s for s in samples if s.x > 2.0]
    assert late and all(len(s.views) == 3 for s in late)  # a known map: a view in every band
    for s in late:
        for view, (near, far) in zip(s.views, gen.config.view_ranges_m, strict=True):
            assert near <= view.range_m < far
            assert view.patch.shape == s.patch.shape and view.known_fraction == 1.0
    assert gen.stats["views"] >= 3 * len(late)
    # the views' ranges grow with the band; without bands there are none
    assert SupervisionConfig(view_ranges_m=()).view_ranges_m == ()
    plain = drive(SampleGenerator(SupervisionConfig(view_ranges_m=())), lambda t: 0.8, 8.0)
    assert plain and all(s.views == () for s in plain)


@pytest.mark.parametrize(
    "ranges", [((3.0, 2.0),), ((-1.0, 2.0),), ((1.0,),), ((0.0, float("nan")),), "3-4"]
)
def test_bad_view_ranges_are_refused(ranges: object) -> None:
    with pytest.raises(Exception, match="view_ranges_m"):
        SupervisionConfig(view_ranges_m=ranges)  # type: ignore[arg-type]
