"""BagWriter -> iter_messages round trips (ROS1 .bag, ROS2 .mcap, .db3 and folder), bag_info,
suggest_topics and BagError cases, on tiny bags written in tmp_path."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from arte.core.types import ImuBatch, PointCloud, Pose
from arte.io.bags import (
    DEFAULT_TOPICS,
    BagError,
    BagInfo,
    BagWriter,
    TopicInfo,
    bag_format,
    bag_info,
    iter_messages,
    suggest_topics,
)
from arte.io.messages import imu_to_batch, odometry_to_pose, stamp_ns, transform_to_pose

NAMES = ["run.bag", "run.mcap", "run.db3", "run"]
POINTS, IMU, ODOM = DEFAULT_TOPICS["points"], DEFAULT_TOPICS["imu"], DEFAULT_TOPICS["odom"]
T0 = 1_700_000_000.0  # a Unix time, as a real bag has


def _cloud_points(msg: object) -> np.ndarray:
    """(N, 3) float32 x, y, z of a PointCloud2 (a dtype built from its fields)."""
    fields = {f.name: f.offset for f in msg.fields}  # type: ignore[attr-defined]
    dtype = np.dtype(
        {
            "names": ["x", "y", "z"],
            "formats": ["<f4"] * 3,
            "offsets": [fields["x"], fields["y"], fields["z"]],
            "itemsize": msg.point_step,  # type: ignore[attr-defined]
        }
    )
    rec = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype)  # type: ignore[attr-defined]
    return np.stack([rec["x"], rec["y"], rec["z"]], axis=1)


def _write_sample(path: Path) -> dict[str, object]:
    rng = np.random.default_rng(0)
    clouds = [
        PointCloud(rng.normal(size=(50 + k, 3)).astype(np.float32), "lidar", T0 + 0.1 * k)
        for k in range(5)
    ]
    imu = ImuBatch(
        T0 + np.arange(100) * 0.005,
        rng.normal(size=(100, 3)).astype(np.float32),
        rng.normal(size=(100, 3)).astype(np.float32),
    )
    odom = [
        Pose.from_xyz_rpy(0.5 * k, 0.1, 0.3, 0.05, -0.02, 0.3 * k, T0 + 0.02 * k) for k in range(25)
    ]
    extrinsic = Pose((0.1, 0.0, 0.55), (0.9, 0.1, 0.2, 0.3), T0)
    with BagWriter(path) as bag:
        bag.write_tf([("base_link", "lidar", extrinsic)], static=True)
        for c in clouds:
            bag.write_pointcloud(POINTS, c)
        bag.write_imu(IMU, imu, "base_link")
        for p in odom:
            bag.write_odometry(ODOM, p, twist=((0.8, 0.0, 0.0), (0.0, 0.0, 0.1)))
            bag.write_tf([("odom", "base_link", p)])
    return {"clouds": clouds, "imu": imu, "odom": odom, "extrinsic": extrinsic}


@pytest.mark.parametrize("name", NAMES)
def test_round_trip(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    sent = _write_sample(path)
    assert path.exists() and not list(tmp_path.glob(".*partial*"))
    if name == "run":
        assert (path / "metadata.yaml").is_file() and (path / "run.db3").is_file()
    else:
        assert path.is_file()
    msgs = list(iter_messages(path))
    times = [m.log_time_ns for m in msgs]
    assert times == sorted(times)

    clouds = [m for m in msgs if m.topic == POINTS]
    assert [m.msgtype for m in clouds] == ["sensor_msgs/msg/PointCloud2"] * 5
    for got, want in zip(clouds, sent["clouds"], strict=True):  # type: ignore[call-overload]
        np.testing.assert_array_equal(_cloud_points(got.msg), want.points)
        assert got.msg.header.frame_id == "lidar"  # type: ignore[attr-defined]
        assert got.msg.point_step == 16 and got.msg.height == 1  # type: ignore[attr-defined]
        assert [f.name for f in got.msg.fields] == ["x", "y", "z", "intensity"]  # type: ignore[attr-defined]
        assert stamp_ns(got.msg.header) == round(want.stamp_s * 1e9) == got.log_time_ns  # type: ignore[attr-defined]

    imu_msgs = [m.msg for m in msgs if m.topic == IMU]
    assert all(m.orientation_covariance[0] == -1.0 for m in imu_msgs)  # type: ignore[attr-defined]
    batch, want_imu = imu_to_batch(imu_msgs), sent["imu"]
    assert [stamp_ns(m.header) for m in imu_msgs] == [round(t * 1e9) for t in want_imu.stamps_s]  # type: ignore[attr-defined]
    np.testing.assert_array_equal(batch.linear_acceleration, want_imu.linear_acceleration)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(batch.angular_velocity, want_imu.angular_velocity)  # type: ignore[attr-defined]

    odom_msgs = [m.msg for m in msgs if m.topic == ODOM]
    for got_msg, want_pose in zip(odom_msgs, sent["odom"], strict=True):  # type: ignore[call-overload]
        pose = odometry_to_pose(got_msg)
        assert pose.position == want_pose.position
        assert pose.orientation == pytest.approx(want_pose.orientation, abs=1e-15)
        assert stamp_ns(got_msg.header) == round(want_pose.stamp_s * 1e9)  # type: ignore[attr-defined]
        assert got_msg.child_frame_id == "base_link"  # type: ignore[attr-defined]
        assert got_msg.twist.twist.linear.x == 0.8  # type: ignore[attr-defined]

    (static,) = [m.msg for m in msgs if m.topic == "/tf_static"]
    (tr,) = static.transforms  # type: ignore[attr-defined]
    assert (tr.header.frame_id, tr.child_frame_id) == ("base_link", "lidar")
    want_ext = sent["extrinsic"]
    assert transform_to_pose(tr).orientation == pytest.approx(want_ext.orientation, abs=1e-15)  # type: ignore[attr-defined]
    assert len([m for m in msgs if m.topic == "/tf"]) == 25


@pytest.mark.parametrize("name", ["run.bag", "run.mcap"])
def test_tf_static_is_latched(tmp_path: Path, name: str) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability

    path = tmp_path / name
    _write_sample(path)
    with AnyReader([path]) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/tf_static"]
        if name.endswith(".bag"):
            assert conn.ext.latching == 1  # type: ignore[union-attr]
        else:
            (qos,) = conn.ext.offered_qos_profiles  # type: ignore[union-attr]
            assert qos.durability == QosDurability.TRANSIENT_LOCAL


def test_bag_info_counts_rates_and_times(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write_sample(path)
    info = bag_info(path)
    assert info.format == "ros2-mcap"
    assert list(info.topics) == sorted(info.topics)
    counts = {t: i.count for t, i in info.topics.items()}
    assert counts == {IMU: 100, ODOM: 25, POINTS: 5, "/tf": 25, "/tf_static": 1}
    assert info.topics[IMU].rate_hz == pytest.approx(200.0)
    assert info.topics[ODOM].rate_hz == pytest.approx(50.0)
    assert info.topics[POINTS].rate_hz == pytest.approx(10.0)
    assert info.topics["/tf_static"].rate_hz == 0.0
    assert info.topics[POINTS].first_s == pytest.approx(T0)
    assert info.duration_s == pytest.approx(0.495)
    assert info.message_count == 156


def _info(*topics: tuple[str, str, int, float]) -> BagInfo:
    rows = {
        name: TopicInfo(name, typ, n, 0, int(round((n - 1) / hz * 1e9)) if hz else 0)
        for name, typ, n, hz in topics
    }
    return BagInfo(Path("x.bag"), "ros1", rows, 0, 10**9)


def test_suggest_topics_prefers_rellis_names_then_the_fastest() -> None:
    cloud, imu, odom = "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry"
    rellis = _info(
        ("/os1_cloud_node/points", cloud, 100, 10.0),
        ("/velodyne_points", cloud, 200, 20.0),
        ("/imu/data", imu, 100, 100.0),
        ("/imu/data_raw", imu, 400, 400.0),
        ("/odometry/filtered", odom, 50, 50.0),
    )
    assert suggest_topics(rellis) == DEFAULT_TOPICS
    other = _info(
        ("/lidar/front", cloud, 50, 5.0),
        ("/ouster/points", cloud, 100, 10.0),
        ("/vectornav/imu", imu, 400, 400.0),
        ("/camera/imu", imu, 200, 200.0),
    )
    assert suggest_topics(other) == {
        "points": "/ouster/points",
        "imu": "/vectornav/imu",
        "odom": None,
    }


def test_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        bag_info(tmp_path / "missing.bag")
    with pytest.raises(BagError, match="unknown bag kind"):
        BagWriter(tmp_path / "run.txt")
    with pytest.raises(BagError, match="unknown bag kind"):
        bag_format(tmp_path / "run.rosbag")
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="not a readable bag"):
        list(iter_messages(tmp_path / "junk.bag"))
    (tmp_path / "folder").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        bag_info(tmp_path / "folder")
    path = tmp_path / "run.bag"
    _write_sample(path)
    with pytest.raises(BagError, match="exists already"):
        BagWriter(path)
    with pytest.raises(BagError, match=r"no topic /nope; the bag has /imu/data, "):
        list(iter_messages(path, topics=["/nope", IMU]))
    with BagWriter(tmp_path / "x.bag") as bag, pytest.raises(BagError, match="negative"):
        bag.write_odometry(ODOM, Pose((0.0, 0.0, 0.0), stamp_s=-1.0))
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        BagWriter(tmp_path / "folder", overwrite=True)


def test_only_the_topics_asked_for(tmp_path: Path) -> None:
    path = tmp_path / "run.bag"
    _write_sample(path)
    got = Counter(m.topic for m in iter_messages(path, topics=[POINTS, ODOM]))
    assert got == {POINTS: 5, ODOM: 25}


@pytest.mark.parametrize("name", ["run.bag", "run.mcap", "run"])
def test_overwrite_and_no_half_written_bag(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    _write_sample(path)
    with pytest.raises(RuntimeError, match="boom"), BagWriter(path, overwrite=True) as bag:
        bag.write_odometry(ODOM, Pose((9.0, 9.0, 9.0), stamp_s=1.0))
        raise RuntimeError("boom")
    assert bag_info(path).topics[ODOM].count == 25  # the old bag is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    with BagWriter(path, overwrite=True) as bag:
        bag.write_odometry(ODOM, Pose((9.0, 9.0, 9.0), stamp_s=1.0))
    assert {t: i.count for t, i in bag_info(path).topics.items()} == {ODOM: 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.parametrize("name", ["run.bag", "run.mcap"])
def test_undecodable_messages_are_skipped_and_counted(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    with BagWriter(path) as bag:
        for k in range(3):
            bag.write_odometry(ODOM, Pose((float(k), 0.0, 0.0), stamp_s=float(k)))
        conn = bag._conns[ODOM]  # a truncated message, as a broken recorder leaves one
        bag._writer.write(conn, 5 * 10**9, b"\x01\x02\x03")
    counter: Counter[str] = Counter()
    poses = [odometry_to_pose(m.msg) for m in iter_messages(path, counter=counter)]
    assert [p.position[0] for p in poses] == [0.0, 1.0, 2.0]
    assert counter == {"skipped": 1, f"skipped:{ODOM}": 1}


def test_rosbags_lives_only_in_io_and_io_imports_only_core() -> None:
    import ast

    src = Path(__file__).resolve().parents[2] / "src" / "arte"
    for py in src.rglob("*.py"):
        for node in ast.walk(ast.parse(py.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                parts = name.split(".")
                if parts[0] == "rosbags":
                    assert py.parent.name == "io", f"{py} imports rosbags"
                if py.parent.name == "io" and parts[0] == "arte" and len(parts) > 1:
                    assert parts[1] in ("core", "io"), f"{py} imports {name}"
