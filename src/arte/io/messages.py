"""ROS message -> core type conversions, duck-typed (numpy and stdlib only).

They accept the messages rosbags deserialises (times have `.sec`/`.nanosec`) and rospy's
(times have `.secs`/`.nsecs`) alike: nothing here imports rosbags or rospy.

Quaternions: ROS orders them (x, y, z, w); `arte.core.Pose` orders them (w, x, y, z). The
conversion happens here and only here.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from arte.core.errors import InputError
from arte.core.types import ImuBatch, Pose


def stamp_ns(header_or_time: object) -> int:
    """Integer nanoseconds of a ROS time, or of a message header's `stamp` (either works)."""
    t = getattr(header_or_time, "stamp", header_or_time)
    if hasattr(t, "sec") and hasattr(t, "nanosec"):  # rosbags, ROS2
        return int(t.sec) * 1_000_000_000 + int(t.nanosec)
    if hasattr(t, "secs") and hasattr(t, "nsecs"):  # rospy
        return int(t.secs) * 1_000_000_000 + int(t.nsecs)
    raise InputError(f"not a ROS time or header: {type(header_or_time).__name__}")


def stamp_s(header_or_time: object) -> float:
    """Seconds (float) of a ROS time, or of a message header's `stamp`."""
    return stamp_ns(header_or_time) / 1e9


def _quat_wxyz(q: object) -> tuple[float, float, float, float]:
    """A ROS quaternion (fields x, y, z, w) as core's (w, x, y, z)."""
    return (float(q.w), float(q.x), float(q.y), float(q.z))  # type: ignore[attr-defined]


def _xyz(v: object) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))  # type: ignore[attr-defined]


def odometry_to_pose(msg: object) -> Pose:
    """The pose of a nav_msgs/Odometry (`pose.pose`, in `header.frame_id`), stamped with its
    header. The twist and the covariances are not kept."""
    try:
        p = msg.pose.pose  # type: ignore[attr-defined]
        return Pose(_xyz(p.position), _quat_wxyz(p.orientation), stamp_s(msg.header))  # type: ignore[attr-defined]
    except AttributeError as exc:
        raise InputError(f"not a nav_msgs/Odometry: {type(msg).__name__} ({exc})") from None


def transform_to_pose(transform_stamped: object) -> Pose:
    """The pose of `child_frame_id` in `header.frame_id` of a geometry_msgs/TransformStamped."""
    try:
        tr = transform_stamped.transform  # type: ignore[attr-defined]
        stamp = stamp_s(transform_stamped.header)  # type: ignore[attr-defined]
        return Pose(_xyz(tr.translation), _quat_wxyz(tr.rotation), stamp)
    except AttributeError as exc:
        raise InputError(
            f"not a geometry_msgs/TransformStamped: {type(transform_stamped).__name__} ({exc})"
        ) from None


def imu_to_batch(msgs: Sequence[object]) -> ImuBatch:
    """One ImuBatch from sensor_msgs/Imu messages, in the order given (their header stamps,
    linear acceleration and angular velocity; the orientation is not used). Stamps must be
    non-decreasing as ImuBatch requires: sort the messages first if they may not be."""
    n = len(msgs)
    if n == 0:
        return ImuBatch.empty()
    stamps = np.empty(n, np.float64)
    acc = np.empty((n, 3), np.float32)
    gyr = np.empty((n, 3), np.float32)
    try:
        for i, m in enumerate(msgs):
            stamps[i] = stamp_s(m.header)  # type: ignore[attr-defined]
            acc[i] = _xyz(m.linear_acceleration)  # type: ignore[attr-defined]
            gyr[i] = _xyz(m.angular_velocity)  # type: ignore[attr-defined]
    except AttributeError as exc:
        raise InputError(f"not a sensor_msgs/Imu: {type(msgs[i]).__name__} ({exc})") from None
    return ImuBatch(stamps, acc, gyr)


def _shifted_time(t: object, shift_ns: int) -> object:
    total = stamp_ns(t) + shift_ns
    out = copy.copy(t)
    sec, nsec = divmod(total, 1_000_000_000)
    if hasattr(t, "nanosec"):
        out.sec, out.nanosec = sec, nsec  # type: ignore[attr-defined]
    else:
        out.secs, out.nsecs = sec, nsec  # type: ignore[attr-defined]
    return out


def shift_stamps(msg: object, shift_ns: int) -> object:
    """A copy of `msg` with its header stamp moved by `shift_ns` nanoseconds, and those of the
    transforms of a tf2_msgs/TFMessage (a clock jump, for tests). Other fields are shared."""
    out = copy.copy(msg)
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):
        new_header = copy.copy(header)
        new_header.stamp = _shifted_time(header.stamp, shift_ns)
        out.header = new_header  # type: ignore[attr-defined]
    transforms = getattr(msg, "transforms", None)
    if transforms is not None:
        out.transforms = [shift_stamps(t, shift_ns) for t in transforms]  # type: ignore[attr-defined]
    return out
