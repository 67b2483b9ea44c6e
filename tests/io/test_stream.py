"""CycleAssembler: the same cycles whatever the interleaving of the topics; dropouts, clock
resets, late messages and bounds counted. FrameTree: static and dynamic chains."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.core.errors import ConfigError
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.io.stream import Cycle, CycleAssembler, FrameTree, StreamConfig


def _imu(t: float) -> ImuBatch:
    return ImuBatch(
        np.array([t]), np.array([[0.0, 0.0, 9.81]], np.float32), np.zeros((1, 3), np.float32)
    )


def _scan(t: float, frame: str = "lidar") -> PointCloud:
    return PointCloud(np.full((4, 3), t, np.float32), frame, t)


def _streams(seconds: float, t0: float = 0.0) -> dict[str, list[tuple[float, object]]]:
    """Odometry at 50 Hz, IMU at 200 Hz, scans at 10 Hz (stamps a little off the grid)."""
    pose = [
        (t0 + i / 50, Pose((i * 0.01, 0.0, 0.0), stamp_s=t0 + i / 50))
        for i in range(int(seconds * 50))
    ]
    imu = [(t0 + i / 200, _imu(t0 + i / 200)) for i in range(int(seconds * 200))]
    scan = [(t0 + i / 10 + 0.003, _scan(t0 + i / 10 + 0.003)) for i in range(int(seconds * 10))]
    return {"pose": pose, "imu": imu, "scan": scan}


def _push(a: CycleAssembler, kind: str, value: object) -> None:
    if kind == "pose":
        a.push_pose(value)  # type: ignore[arg-type]
    elif kind == "imu":
        a.push_imu(value)  # type: ignore[arg-type]
    else:
        a.push_scan(value)  # type: ignore[arg-type]


def _run(
    order: list[tuple[str, object]], config: StreamConfig | None = None
) -> tuple[list[Cycle], CycleAssembler]:
    a = CycleAssembler(config)
    out: list[Cycle] = []
    for kind, value in order:
        _push(a, kind, value)
        out.extend(a.pop())
    out.extend(a.flush())
    return out, a


def _sorted(streams: dict[str, list[tuple[float, object]]]) -> list[tuple[str, object]]:
    items = [(t, k, v) for k, rows in streams.items() for t, v in rows]
    items.sort(key=lambda r: (r[0], r[1]))
    return [(k, v) for _, k, v in items]


def _signature(cycles: list[Cycle]) -> list[tuple]:
    return [
        (
            tuple(p.stamp_s for p in c.poses),
            tuple(c.imu.stamps_s.tolist()) if c.imu is not None else (),
            c.scan.stamp_s if c.scan is not None else None,
            c.end_s,
        )
        for c in cycles
    ]


def test_a_cycle_per_scan_with_the_bracketing_pose() -> None:
    cycles, a = _run(_sorted(_streams(2.0)))
    scans = [c for c in cycles if c.scan is not None]
    assert len(scans) == 20
    for c in scans[:-1]:
        assert c.scan is not None and c.imu is not None
        # the last pose of the cycle is the first one at or after the scan
        assert c.poses[-1].stamp_s >= c.scan.stamp_s
        assert c.poses[-1].stamp_s - c.scan.stamp_s < 1 / 50 + 1e-9
        assert c.imu.stamps_s[-1] <= c.end_s
    # nothing lost, nothing twice
    assert sum(len(c.poses) for c in cycles) == 100
    assert sum(len(c.imu) for c in cycles if c.imu is not None) == 400
    assert not a.counts, a.counts


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_any_interleaving_that_keeps_each_topic_in_order_gives_the_same_cycles(seed: int) -> None:
    rnd = random.Random(seed)
    streams = _streams(1.5)
    reference, _ = _run(_sorted(streams))
    # merge the three topics at random, each in its own order (as TCPROS delivers them),
    # each topic delayed by up to 0.8 s of arrival jitter
    queues = {k: list(v) for k, v in streams.items()}
    order: list[tuple[str, object]] = []
    delay = {k: rnd.uniform(0.0, 0.8) for k in queues}
    while any(queues.values()):
        live = [k for k in queues if queues[k]]
        k = min(live, key=lambda k: queues[k][0][0] + delay[k] + rnd.uniform(0, 0.05))
        order.append((k, queues[k].pop(0)[1]))
    cycles, a = _run(order)
    assert _signature(cycles) == _signature(reference)
    assert not any(key.startswith("late") for key in a.counts)


def test_a_lidar_dropout_runs_cycles_without_a_scan() -> None:
    s = _streams(4.0)
    s["scan"] = [r for r in s["scan"] if not 1.0 <= r[0] < 3.0]
    cycles, a = _run(_sorted(s), StreamConfig(idle_cycle_s=0.5))
    idle = [c for c in cycles if c.scan is None]
    assert a.counts["idle_cycle"] >= 3
    assert all(c.end_s - c.poses[0].stamp_s <= 0.5 + 1e-9 for c in idle if c.poses)
    assert sum(len(c.poses) for c in cycles) == 200  # every pose still goes through


def test_an_odometry_dropout_lets_scans_through_counted() -> None:
    s = _streams(5.0)
    s["pose"] = [r for r in s["pose"] if not 1.0 <= r[0] < 3.5]
    cycles, a = _run(_sorted(s))
    assert a.counts["scan_without_odom"] >= 5
    assert a.counts["gap_pose"] == 1
    assert sum(c.scan is not None for c in cycles) == 50


def test_a_clock_jump_flushes_and_starts_afresh() -> None:
    first = _streams(1.0, t0=100.0)
    second = _streams(1.0, t0=0.0)
    cycles, a = _run(_sorted(first) + _sorted(second))
    assert a.counts["clock_jump"] >= 1
    assert sum(c.scan is not None for c in cycles) == 20
    assert sum(len(c.poses) for c in cycles) == 100
    ends = [c.end_s for c in cycles]
    assert max(ends) >= 100 and min(ends) < 2


def test_late_messages_go_into_the_next_cycle_counted() -> None:
    order = _sorted(_streams(1.0))
    late = Pose((9.0, 0.0, 0.0), stamp_s=0.05)
    cycles, a = _run([*order, ("pose", late)])
    assert a.counts["late_pose"] == 1
    assert any(p is late for c in cycles for p in c.poses)


def test_buffers_are_bounded_when_no_scan_is_placed() -> None:
    cfg = StreamConfig(max_pending_s=1.0, max_pending_scans=3, idle_cycle_s=100.0)
    a = CycleAssembler(cfg)
    for i in range(500):  # IMU only, 2.5 s: the horizon drops the oldest
        a.push_imu(_imu(i / 200))
    assert a.pending()["imu"] <= 201
    assert a.counts["overflow_imu"] >= 290
    for i in range(10):  # scans far in the future: at most 3 wait
        a.push_scan(_scan(10.0 + i * 0.01))
    assert a.pending()["scan"] <= 3


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="scan_wait_s"):
        StreamConfig(scan_wait_s=0.0)
    with pytest.raises(ConfigError, match="max_pending_scans"):
        StreamConfig(max_pending_scans=0)


def test_frame_tree_static_chain_and_dynamic_edges() -> None:
    tree = FrameTree()
    tree.add("base_link", "mount", Pose((0.1, 0.0, 0.3)), static=True)
    tree.add("mount", "lidar", Pose.from_xyz_rpy(0.0, 0.0, 0.15, yaw_rad=math.pi / 2), static=True)
    p = tree.lookup("base_link", "lidar", 0.0)
    assert p is not None
    assert np.allclose(p.position, (0.1, 0.0, 0.45))
    assert math.isclose(p.yaw_rad, math.pi / 2, abs_tol=1e-9)
    # the inverse direction
    q = tree.lookup("lidar", "base_link", 0.0)
    assert q is not None and np.allclose(p.compose(q).position, 0.0, atol=1e-9)
    assert tree.lookup("base_link", "camera", 0.0) is None
    # a dynamic edge: the latest at or before the stamp
    tree.add("base_link", "arm", Pose((1.0, 0.0, 0.0), stamp_s=1.0), static=False)
    tree.add("base_link", "arm", Pose((2.0, 0.0, 0.0), stamp_s=2.0), static=False)
    assert tree.lookup("base_link", "arm", 1.5).position[0] == 1.0  # type: ignore[union-attr]
    assert tree.lookup("base_link", "arm", 9.0).position[0] == 2.0  # type: ignore[union-attr]
    assert tree.lookup("base_link", "arm", 0.0).position[0] == 1.0  # type: ignore[union-attr]
    # through the common ancestor
    r = tree.lookup("lidar", "arm", 2.0)
    assert r is not None


def test_scan_extrinsic_comes_from_the_tree() -> None:
    tree = FrameTree()
    a = CycleAssembler(frames=tree)
    tree.add("base_link", "os1_lidar", Pose((0.2, 0.0, 0.5)), static=True)
    cycles, _ = [], None
    for kind, value in _sorted(_streams(0.5)):
        if kind == "scan":
            value = _scan(value.stamp_s, "os1_lidar")  # type: ignore[attr-defined]
        _push(a, kind, value)
        cycles.extend(a.pop())
    cycles.extend(a.flush())
    with_scan = [c for c in cycles if c.scan is not None]
    assert with_scan and all(c.extrinsic is not None for c in with_scan)
    assert with_scan[0].extrinsic.position == (0.2, 0.0, 0.5)  # type: ignore[union-attr]
