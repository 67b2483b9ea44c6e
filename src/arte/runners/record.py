"""Record a simulator drive as a ROS bag (what a robot's rosbag record would hold), and damage
bags for tests (gaps, clock jumps, a silent topic).

The bag holds only what a robot has, under RELLIS-3D's topic names (`arte.io.bags.DEFAULT_TOPICS`):

    /os1_cloud_node/points  sensor_msgs/PointCloud2  frame "lidar"      one per scan (LiDAR rate)
    /imu/data               sensor_msgs/Imu          frame "base_link"  every sample (IMU rate)
    /odometry/filtered      nav_msgs/Odometry        odom -> base_link  every odometry message
    /tf                     tf2_msgs/TFMessage       odom -> base_link  with every odometry message
    /tf_static              tf2_msgs/TFMessage       base_link -> lidar once, at the start

The simulator's IMU is the body frame, so its messages carry frame "base_link" (no extra TF).
The odometry's twist is the finite difference of consecutive odometry poses, in base_link.
No truth (world pose, terrain) goes into the bag.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from arte.core.errors import InputError
from arte.core.io import atomic_write_bytes
from arte.core.settings import to_mapping
from arte.core.types import ImuBatch, Pose
from arte.core.world import World
from arte.io.bags import DEFAULT_TOPICS, BagMessage, BagWriter, copy_bag
from arte.io.messages import shift_stamps
from arte.runners.tour import ROAM_GOAL_RADIUS_M, PurePursuit, roam_path

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
LIDAR_FRAME = "lidar"


STAMP_OFFSET_S = 1_700_000_000.0
"""Default clock of a recording: Unix time 2023-11-14T22:13:20Z at the simulator's t = 0."""


@dataclass(frozen=True, slots=True)
class RecordResult:
    """What `record` wrote: the bag, the messages per topic, the simulated span."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    sim_time_s: float = 0.0
    reason: str | None = None
    settings: Path | None = None
    """The settings file beside the bag (`settings_path`): the simulated robot's geometry in
    the layout `arte bag process --config` and `arte ros node --config` read."""


def settings_path(bag: str | Path) -> Path:
    """`run.bag` -> `run.arte.yaml` (beside the bag; for a rosbag2 folder `run`, beside it)."""
    p = Path(bag)
    stem = p.name[: -len(p.suffix)] if p.suffix in (".bag", ".mcap", ".db3") else p.name
    return p.with_name(f"{stem}.arte.yaml")


def write_settings(bag: str | Path, world: World) -> Path:
    """Write the robot's geometry beside the bag (see `RecordResult.settings`)."""
    text = (
        "# ARTE settings for this recording (arte bag process --config / arte ros node --config):\n"
        "# the simulated robot's geometry; the other settings keep their defaults.\n"
        + yaml.safe_dump({"arte": {"robot": to_mapping(world.robot.geometry())}}, sort_keys=False)
    )
    return atomic_write_bytes(settings_path(bag), text.encode())


def _twist(prev: Pose | None, pose: Pose) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """Body-frame (linear, angular) velocity from two consecutive poses, or None."""
    if prev is None or pose.stamp_s <= prev.stamp_s:
        return None
    dt = pose.stamp_s - prev.stamp_s
    d_world = (np.asarray(pose.position) - np.asarray(prev.position)) / dt
    lin = pose.rotation_matrix().T @ d_world
    dr, dp, dy = (a - b for a, b in zip(pose.rpy, prev.rpy, strict=True))
    ang = tuple(math.atan2(math.sin(d), math.cos(d)) / dt for d in (dr, dp, dy))
    return (float(lin[0]), float(lin[1]), float(lin[2])), ang


def record(
    out: str | Path,
    env: str = "env2",
    condition: str = "online",
    seconds: float = 30.0,
    seed: int = 0,
    *,
    world: World | None = None,
    overwrite: bool = False,
    stamp_offset_s: float = STAMP_OFFSET_S,
    progress: Callable[[float, float], None] | None = None,
) -> RecordResult:
    """Drive `env`/`condition` (seed `seed`) along `roam_path` with the scripted pure-pursuit
    driver for `seconds` simulated seconds and write what the robot sensed to the bag `out`
    (.bag, .mcap, .db3 or a folder: see `arte.io.bags`). ARTE does not run.

    `world`: a world to drive instead of building one (it is reset first; tests reuse one).
    `stamp_offset_s` is added to every stamp: the simulator starts at 0 s, ROS1 tools refuse
    time zero (`rosbag play` drops a message logged at 0), and a real bag's clock is Unix time;
    the default puts the run on 2023-11-14 (`STAMP_OFFSET_S`). `progress(sim_s, seconds)` is called every control period."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise InputError(f"seconds must be > 0, got {seconds!r}")
    if not (math.isfinite(stamp_offset_s) and stamp_offset_s >= 0):
        raise InputError(f"stamp_offset_s must be >= 0, got {stamp_offset_s!r}")
    if world is None:
        from arte.sim import make_world

        world = make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    else:
        world.reset()
    off = float(stamp_offset_s)

    def shifted(p: Pose) -> Pose:
        return replace(p, stamp_s=p.stamp_s + off)

    topics = DEFAULT_TOPICS
    path = roam_path(world)
    follower = PurePursuit(path)
    reason: str | None = "time"
    t0 = world.time_s
    with BagWriter(out, overwrite) as bag:
        extrinsic = replace(world.lidar_extrinsic, stamp_s=t0 + off)
        bag.write_tf([(BASE_FRAME, LIDAR_FRAME, extrinsic)], static=True)
        prev: Pose | None = None
        pose = world.pose
        while world.time_s - t0 < seconds:
            cmd = follower.command(pose)
            if cmd is None:  # the tour's end: tour back the other way
                path = list(reversed(path))
                follower = PurePursuit(path)
                cmd = follower.command(pose) or (0.0, 0.0)
            step = world.step(cmd)
            pose = step.true_pose  # the driver steers on the truth; it is not recorded
            imu = step.imu
            if len(imu):
                bag.write_imu(
                    topics["imu"],
                    ImuBatch(imu.stamps_s + off, imu.linear_acceleration, imu.angular_velocity),
                    BASE_FRAME,
                )
            for odom in step.odom_poses:
                odom = shifted(odom)
                bag.write_odometry(
                    topics["odom"], odom, ODOM_FRAME, BASE_FRAME, twist=_twist(prev, odom)
                )
                bag.write_tf([(ODOM_FRAME, BASE_FRAME, odom)])
                prev = odom
            if step.scan is not None:
                scan = replace(step.scan, stamp_s=step.scan.stamp_s + off)
                bag.write_pointcloud(topics["points"], scan, LIDAR_FRAME)
            if progress is not None:
                progress(min(world.time_s - t0, seconds), seconds)
            if step.done:
                reason = step.reason
                break
        counts = dict(bag.counts)
    return RecordResult(Path(out), counts, world.time_s - t0, reason, write_settings(out, world))


def damage_bag(
    src: str | Path,
    dst: str | Path,
    gap: tuple[float, float] | None = None,
    clock_jump_at_s: float | None = None,
    jump_s: float = 0.0,
    drop_topic: tuple[str, float, float] | None = None,
    overwrite: bool = False,
) -> Counter[str]:
    """Copy the bag `src` to `dst` (same ROS version), damaged for tests. Times are the source's
    log times in seconds:

    - `gap=(t0, t1)`: every message with t0 <= t < t1 is dropped (a recorder that stalled);
    - `clock_jump_at_s`: every message at or after it has its header stamps (TF's too) and its
      log time moved by `jump_s` (e.g. -50 or +1000: a clock that jumped);
    - `drop_topic=(topic, t0, t1)`: that topic's messages with t0 <= t < t1 are dropped.

    Returns the messages written per topic. BagError when a shifted time would be negative."""
    jump_ns = int(round(jump_s * 1e9))

    def inside(t_ns: int, span: tuple[float, float]) -> bool:
        return span[0] * 1e9 <= t_ns < span[1] * 1e9

    def edit(m: BagMessage) -> BagMessage | None:
        if gap is not None and inside(m.log_time_ns, gap):
            return None
        if drop_topic is not None:
            topic, d0, d1 = drop_topic
            if m.topic == topic and inside(m.log_time_ns, (d0, d1)):
                return None
        if clock_jump_at_s is not None and m.log_time_ns >= clock_jump_at_s * 1e9:
            return m._replace(log_time_ns=m.log_time_ns + jump_ns, msg=shift_stamps(m.msg, jump_ns))
        return m

    return copy_bag(src, dst, edit, overwrite=overwrite)
