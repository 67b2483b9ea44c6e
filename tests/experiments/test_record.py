"""`record` (a simulator drive -> a bag), `damage_bag`, and the `sim record` / `bag info` CLI."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from typer.testing import CliRunner

from arte.cli.main import app
from arte.core.types import ImuBatch, Pose
from arte.io.bags import DEFAULT_TOPICS, BagError, BagWriter, bag_info, iter_messages
from arte.io.messages import odometry_to_pose, stamp_ns, transform_to_pose
from arte.runners.record import STAMP_OFFSET_S, damage_bag, record
from arte.runners.tour import ROAM_GOAL_RADIUS_M
from arte.sim import SimWorld, make_world

SECONDS = 3.0
POINTS, IMU, ODOM = DEFAULT_TOPICS["points"], DEFAULT_TOPICS["imu"], DEFAULT_TOPICS["odom"]


@pytest.fixture(scope="module")
def world() -> SimWorld:
    """env2/online seed 0, built once (about 10 s) and reset by every recording."""
    return make_world("env2", "online", 0, goal_radius_m=ROAM_GOAL_RADIUS_M)


@pytest.fixture(scope="module")
def recorded(world: SimWorld, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("rec")
    paths = {}
    for name in ("run.bag", "run.mcap"):
        res = record(out / name, seconds=SECONDS, world=world)
        assert res.path == out / name and res.reason == "time"
        assert res.sim_time_s == pytest.approx(SECONDS, abs=0.1)
        paths[name] = res.path
    return paths


@pytest.mark.parametrize("name", ["run.bag", "run.mcap"])
def test_recorded_bag_holds_what_a_robot_has(
    recorded: dict[str, Path], world: SimWorld, name: str
) -> None:
    cfg = world.config
    info = bag_info(recorded[name])
    assert set(info.topics) == {POINTS, IMU, ODOM, "/tf", "/tf_static"}
    counts = {t: i.count for t, i in info.topics.items()}
    assert abs(counts[POINTS] - SECONDS * cfg.lidar.rate_hz) <= 2
    assert abs(counts[IMU] - SECONDS * cfg.imu.rate_hz) <= 0.02 * SECONDS * cfg.imu.rate_hz
    assert abs(counts[ODOM] - SECONDS * cfg.odom.rate_hz) <= 0.05 * SECONDS * cfg.odom.rate_hz
    assert counts["/tf"] == counts[ODOM] and counts["/tf_static"] == 1
    assert info.topics[IMU].rate_hz == pytest.approx(cfg.imu.rate_hz, rel=0.01)

    frames: dict[str, set[tuple[str, str]]] = {}
    static: list[object] = []
    odom_poses: list[Pose] = []
    for m in iter_messages(recorded[name]):
        header = getattr(m.msg, "header", None)
        if header is not None:
            child = getattr(m.msg, "child_frame_id", "")
            frames.setdefault(m.topic, set()).add((header.frame_id, child))
            assert stamp_ns(header) == m.log_time_ns
        if m.topic == "/tf_static":
            static.extend(m.msg.transforms)  # type: ignore[attr-defined]
        if m.topic == ODOM:
            odom_poses.append(odometry_to_pose(m.msg))
    assert frames == {
        POINTS: {("lidar", "")},
        IMU: {("base_link", "")},
        ODOM: {("odom", "base_link")},
    }
    (tr,) = static
    assert (tr.header.frame_id, tr.child_frame_id) == ("base_link", "lidar")  # type: ignore[attr-defined]
    ext, got = world.lidar_extrinsic, transform_to_pose(tr)
    assert got.position == ext.position and got.orientation == ext.orientation
    # the robot drove: the odometry moved forward, and the twist says so
    assert odom_poses[-1].position[0] - odom_poses[0].position[0] > 0.5


def test_recording_is_reproducible_and_offset(world: SimWorld, tmp_path: Path) -> None:
    a = record(tmp_path / "a.bag", seconds=0.5, world=world)
    b = record(tmp_path / "b.bag", seconds=0.5, world=world, stamp_offset_s=STAMP_OFFSET_S + 1000.0)
    ma = [m for m in iter_messages(a.path, topics=[ODOM])]
    mb = [m for m in iter_messages(b.path, topics=[ODOM])]
    assert a.counts == b.counts and len(ma) == len(mb) > 0
    assert all(y.log_time_ns - x.log_time_ns == 1000 * 10**9 for x, y in zip(ma, mb, strict=True))
    pa, pb = odometry_to_pose(ma[-1].msg), odometry_to_pose(mb[-1].msg)
    assert pa.position == pb.position
    with pytest.raises(BagError, match="exists already"):
        record(a.path, seconds=0.5, world=world)


def _synthetic(path: Path) -> None:
    """Odometry at 10 Hz and IMU at 100 Hz from 100 s to 110 s, one static TF."""
    with BagWriter(path) as bag:
        bag.write_tf([("base_link", "lidar", Pose((0.1, 0.0, 0.5), stamp_s=100.0))], static=True)
        for k in range(100):
            bag.write_odometry(ODOM, Pose((0.1 * k, 0.0, 0.0), stamp_s=100.0 + 0.1 * k))
            bag.write_tf(
                [("odom", "base_link", Pose((0.1 * k, 0.0, 0.0), stamp_s=100.0 + 0.1 * k))]
            )
        stamps = 100.0 + 0.01 * np.arange(1000)
        zeros = np.zeros((1000, 3), np.float32)
        bag.write_imu(IMU, ImuBatch(stamps, zeros, zeros))


@pytest.mark.parametrize(("name", "jump_s"), [("src.bag", -50.0), ("src.mcap", 1000.0)])
def test_damage_bag(tmp_path: Path, name: str, jump_s: float) -> None:
    src = tmp_path / name
    _synthetic(src)
    dst = tmp_path / ("dst" + src.suffix)
    written = damage_bag(
        src, dst, gap=(102.0, 103.0), clock_jump_at_s=107.0, jump_s=jump_s,
        drop_topic=(IMU, 105.0, 106.0),
    )  # fmt: skip
    # a 1 s gap (10 odometry, 10 tf, 100 IMU); 1 s more of IMU dropped
    assert written == Counter({ODOM: 90, "/tf": 90, IMU: 800, "/tf_static": 1})
    info = bag_info(dst)
    assert {t: i.count for t, i in info.topics.items()} == dict(written)
    jump_ns = round(jump_s * 1e9)
    odom = [(m.log_time_ns, stamp_ns(m.msg.header)) for m in iter_messages(dst, topics=[ODOM])]  # type: ignore[attr-defined]
    assert all(log == stamp for log, stamp in odom)
    # unshifted stamps stay in [100, 110) s; shifted ones land outside it for both jumps
    before = [s for s, _ in odom if 100 * 10**9 <= s < 110 * 10**9]
    after = sorted(s - jump_ns for s, _ in odom if not 100 * 10**9 <= s < 110 * 10**9)
    assert len(before) == 60 and len(after) == 30
    assert all(s < 102 * 10**9 or 103 * 10**9 <= s < 107 * 10**9 for s in before)
    assert after[0] == 107 * 10**9 and after[-1] == 109_900_000_000
    tf_after = [
        stamp_ns(m.msg.transforms[0].header) - jump_ns  # type: ignore[attr-defined]
        for m in iter_messages(dst, topics=["/tf"])
        if not 100 * 10**9 <= m.log_time_ns < 110 * 10**9
    ]
    assert len(tf_after) == 30 and min(tf_after) == 107 * 10**9
    with pytest.raises(BagError, match="negative"):
        damage_bag(src, tmp_path / ("neg" + src.suffix), clock_jump_at_s=101.0, jump_s=-500.0)
    assert not (tmp_path / ("neg" + src.suffix)).exists()
    with pytest.raises(BagError, match="between ROS1 and ROS2"):
        damage_bag(src, tmp_path / ("x.mcap" if name.endswith(".bag") else "x.bag"))


def test_cli_sim_record_and_bag_info(
    world: SimWorld, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def reuse(*args: object, **kwargs: object) -> SimWorld:
        assert args[:3] == ("env2", "online", 0)
        world.reset()
        return world

    monkeypatch.setattr("arte.sim.make_world", reuse)
    runner = CliRunner()
    out = tmp_path / "cli.mcap"
    res = runner.invoke(app, ["sim", "record", "--seconds", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.is_file() and POINTS in res.output and "messages" in res.output
    again = runner.invoke(app, ["sim", "record", "--seconds", "1", "--out", str(out)])
    assert again.exit_code == 2 and "exists already" in again.output

    res = runner.invoke(app, ["bag", "info", str(out)])
    assert res.exit_code == 0, res.output
    assert "sensor_msgs/msg/PointCloud2" in res.output and "200.0" in res.output
    assert f"arte bag process {out} --points {POINTS} --imu {IMU} --odom {ODOM}" in res.output
    res = runner.invoke(app, ["bag", "info", str(tmp_path / "missing.bag")])
    assert res.exit_code == 2 and "no such bag" in res.output
