"""ROS messages (from rospy or from rosbags: the same fields) into a `CycleAssembler`.

One `MessageFeeder` serves the live node and the bag processor, so both turn the same messages
into the same cycles. Messages that cannot be converted (a malformed PointCloud2, a NaN pose)
are dropped and counted in `dropped`, never raised: bad sensor data is not an error.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from arte.core.errors import InputError
from arte.core.types import ImuBatch, PointCloud
from arte.io.messages import imu_to_batch, odometry_to_pose, stamp_s, transform_to_pose
from arte.io.pointcloud2 import safe_read_xyz
from arte.io.stream import Cycle, CycleAssembler, FrameTree, PoseGate, StreamConfig

log = logging.getLogger("arte.io")

KINDS = ("points", "imu", "odom", "tf", "tf_static")
"""What a topic carries: sensor_msgs/PointCloud2, sensor_msgs/Imu, nav_msgs/Odometry,
tf2_msgs/TFMessage (dynamic), tf2_msgs/TFMessage (static)."""


MAX_ACCEL_MPS2 = 2000.0
"""Largest |linear acceleration| taken from an IMU message, m/s^2 (about 200 g; IMUs measure
up to 16 g or so): beyond it, or not finite, the message is garbage (a flipped byte in a bag
without checksums, a driver fault), dropped and counted as "imu_out_of_range"."""
MAX_GYRO_RADPS = 200.0
"""Largest |angular velocity| taken, rad/s (gyros measure up to about 35 rad/s)."""


def _imu_plausible(batch: ImuBatch) -> bool:
    acc, gyro = batch.linear_acceleration, batch.angular_velocity
    with np.errstate(invalid="ignore"):
        return bool(
            np.isfinite(batch.stamps_s).all()
            and (np.abs(acc) <= MAX_ACCEL_MPS2).all()
            and (np.abs(gyro) <= MAX_GYRO_RADPS).all()
        )


@dataclass(frozen=True, slots=True)
class Topics:
    """The topics ARTE reads. Defaults: RELLIS-3D's layout (docs/bags.md).

    Attributes:
        points, imu, odom: sensor_msgs/PointCloud2, sensor_msgs/Imu, nav_msgs/Odometry.
        tf, tf_static: tf2_msgs/TFMessage, for the base -> LiDAR extrinsic.
    """

    points: str = "/os1_cloud_node/points"
    imu: str = "/imu/data"
    odom: str = "/odometry/filtered"
    tf: str = "/tf"
    tf_static: str = "/tf_static"

    def by_topic(self) -> dict[str, str]:
        """topic -> kind."""
        return {getattr(self, k): k for k in KINDS}


@dataclass(slots=True)
class MessageFeeder:
    """Converts messages by kind and pushes them into an assembler; `cycles()` pops the
    completed ones.

    Args:
        base_frame: the robot's base frame (the extrinsic is base_frame -> the cloud's frame).
        stream: the assembler's cutting rules.
        gate: drops odometry outliers before the assembler (counted as "odom_outlier"); None
            takes every pose.
    """

    base_frame: str = "base_link"
    stream: StreamConfig = field(default_factory=StreamConfig)
    frames: FrameTree = field(default_factory=FrameTree)
    gate: PoseGate | None = None
    assembler: CycleAssembler = field(init=False)
    dropped: Counter[str] = field(default_factory=Counter)
    """Messages dropped before the assembler, by reason ("pointcloud2_short", "odom_bad", ...)."""
    fed: Counter[str] = field(default_factory=Counter)
    """Messages fed, by kind."""

    def __post_init__(self) -> None:
        self.assembler = CycleAssembler(self.stream, self.base_frame, self.frames)

    def feed(self, kind: str, msg: object) -> None:
        """One message of `kind` (one of KINDS)."""
        self.fed[kind] += 1
        try:
            if kind == "points":
                points = safe_read_xyz(msg, self.dropped)
                if points is None:
                    return
                header = msg.header  # type: ignore[attr-defined]
                frame = str(header.frame_id).lstrip("/") or "lidar"
                self.assembler.push_scan(PointCloud(points, frame, stamp_s(header.stamp)))
            elif kind == "imu":
                with np.errstate(over="ignore"):  # a float64 beyond float32: inf, dropped
                    batch = imu_to_batch([msg])
                if not _imu_plausible(batch):
                    self.dropped["imu_out_of_range"] += 1
                    return
                self.assembler.push_imu(batch)
            elif kind == "odom":
                pose = odometry_to_pose(msg)
                if self.gate is not None and not self.gate.accept(pose):
                    self.dropped["odom_outlier"] += 1
                    if self.dropped["odom_outlier"] <= 3:
                        log.warning(
                            "dropped an odometry outlier at %.3f s (%.1f, %.1f): beyond the "
                            "motion bound", pose.stamp_s, pose.position[0], pose.position[1],
                        )  # fmt: skip
                    return
                self.assembler.push_pose(pose)
            elif kind in ("tf", "tf_static"):
                for t in msg.transforms:  # type: ignore[attr-defined]
                    self.frames.add(
                        str(t.header.frame_id),
                        str(t.child_frame_id),
                        transform_to_pose(t),
                        static=kind == "tf_static",
                    )
            else:
                raise InputError(f"unknown message kind {kind!r}; known: {list(KINDS)}")
        except InputError as exc:
            if kind not in KINDS:
                raise
            self.dropped[f"{kind}_bad"] += 1
            if self.dropped[f"{kind}_bad"] <= 3:
                log.warning("dropped a %s message: %s", kind, exc)
        except (AttributeError, TypeError, ValueError) as exc:  # not the message it claims
            self.dropped[f"{kind}_malformed"] += 1
            if self.dropped[f"{kind}_malformed"] <= 3:
                log.warning("dropped a malformed %s message: %s", kind, exc)

    def feed_all(self, items: Iterable[tuple[str, object]]) -> list[Cycle]:
        """Feed (kind, message) pairs; the completed cycles."""
        for kind, msg in items:
            self.feed(kind, msg)
        return self.assembler.pop()

    def cycles(self) -> list[Cycle]:
        """The cycles completed since the last call."""
        return self.assembler.pop()

    def flush(self) -> list[Cycle]:
        """Every pending message as cycles (end of a bag, shutdown)."""
        return self.assembler.flush()

    def restart(self) -> None:
        """A new clock segment: the assembler and the gate start afresh (flush first)."""
        self.assembler.restart()
        if self.gate is not None:
            self.gate.reset()

    def events(self) -> dict[str, int]:
        """Everything dropped or out of the ordinary, one flat mapping for a summary or the
        diagnostics."""
        out: dict[str, int] = dict(self.dropped)
        out.update(self.assembler.counts)
        return out


def counts_of(mapping: Mapping[str, int]) -> str:
    """ "a 1, b 2" for a log line."""
    return ", ".join(f"{k} {v}" for k, v in sorted(mapping.items())) or "none"
