"""The ROS message -> core converters, on rosbags messages and on rospy-like ones."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from arte.core.errors import InputError
from arte.core.types import Pose
from arte.io.messages import (
    imu_to_batch,
    odometry_to_pose,
    shift_stamps,
    stamp_ns,
    stamp_s,
    transform_to_pose,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def _header(sec: int, nsec: int, frame: str = "odom") -> object:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def _odom(sec: int, nsec: int, xyz: tuple[float, ...], xyzw: tuple[float, ...]) -> object:
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=xyz[0], y=xyz[1], z=xyz[2]),
        orientation=T["geometry_msgs/msg/Quaternion"](x=xyzw[0], y=xyzw[1], z=xyzw[2], w=xyzw[3]),
    )
    twist = T["geometry_msgs/msg/Twist"](
        linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return T["nav_msgs/msg/Odometry"](
        header=_header(sec, nsec),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )


def test_stamps_of_rosbags_and_rospy_times() -> None:
    h = _header(12, 345_678_901)
    assert stamp_ns(h) == 12_345_678_901
    assert stamp_ns(h.stamp) == 12_345_678_901
    assert stamp_s(h) == pytest.approx(12.345678901, abs=1e-12)
    rospy_time = SimpleNamespace(secs=3, nsecs=5)
    assert stamp_ns(rospy_time) == 3_000_000_005
    assert stamp_ns(SimpleNamespace(stamp=rospy_time)) == 3_000_000_005
    with pytest.raises(InputError, match="not a ROS time"):
        stamp_ns(object())


def test_odometry_quaternion_order_is_converted() -> None:
    # ROS (x, y, z, w): a 90 degree yaw is (0, 0, sin 45, cos 45)
    s = float(np.sqrt(0.5))
    pose = odometry_to_pose(_odom(2, 500_000_000, (1.0, 2.0, 3.0), (0.0, 0.0, s, s)))
    assert pose.position == (1.0, 2.0, 3.0)
    assert pose.orientation == pytest.approx((s, 0.0, 0.0, s))
    assert pose.yaw_rad == pytest.approx(np.pi / 2)
    assert pose.stamp_s == 2.5
    with pytest.raises(InputError, match="Odometry"):
        odometry_to_pose(SimpleNamespace(header=_header(0, 0)))


def test_transform_to_pose() -> None:
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=_header(1, 0, "base_link"),
        child_frame_id="lidar",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.0, z=0.55),
            rotation=T["geometry_msgs/msg/Quaternion"](x=1.0, y=0.0, z=0.0, w=0.0),
        ),
    )
    pose = transform_to_pose(tr)
    assert pose == Pose((0.1, 0.0, 0.55), (0.0, 1.0, 0.0, 0.0), 1.0)


def _imu(sec: int, nsec: int, acc: tuple[float, ...], gyr: tuple[float, ...]) -> object:
    v = T["geometry_msgs/msg/Vector3"]
    return T["sensor_msgs/msg/Imu"](
        header=_header(sec, nsec, "base_link"),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=v(x=gyr[0], y=gyr[1], z=gyr[2]),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v(x=acc[0], y=acc[1], z=acc[2]),
        linear_acceleration_covariance=np.zeros(9),
    )


def test_imu_to_batch() -> None:
    msgs = [_imu(0, 5_000_000 * k, (0.1 * k, 0.0, 9.81), (0.0, 0.0, 0.2)) for k in range(4)]
    batch = imu_to_batch(msgs)
    assert len(batch) == 4
    assert batch.stamps_s.dtype == np.float64 and batch.linear_acceleration.dtype == np.float32
    np.testing.assert_allclose(batch.stamps_s, [0.0, 0.005, 0.01, 0.015])
    np.testing.assert_allclose(batch.linear_acceleration[:, 0], [0.0, 0.1, 0.2, 0.3], rtol=1e-6)
    np.testing.assert_allclose(batch.angular_velocity[:, 2], 0.2, rtol=1e-6)
    assert len(imu_to_batch([])) == 0


def test_shift_stamps_moves_headers_and_transforms_only_in_the_copy() -> None:
    odom = _odom(10, 0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    moved = shift_stamps(odom, -1_500_000_000)
    assert stamp_ns(moved.header) == 8_500_000_000  # type: ignore[attr-defined]
    assert stamp_ns(odom.header) == 10_000_000_000  # type: ignore[attr-defined]
    tf = T["tf2_msgs/msg/TFMessage"](
        transforms=[
            T["geometry_msgs/msg/TransformStamped"](
                header=_header(5, 0), child_frame_id="base_link", transform=None
            )
        ]
    )
    moved_tf = shift_stamps(tf, 1_000_000_000)
    assert stamp_ns(moved_tf.transforms[0].header) == 6_000_000_000  # type: ignore[attr-defined]
    assert stamp_ns(tf.transforms[0].header) == 5_000_000_000
