"""From timestamped sensor messages to `Arte.process` cycles, the same way live and offline.

A ROS node gets its topics in an order the network decides; a bag gives them in the order they
were logged. `CycleAssembler` orders what it is given by the messages' own stamps and cuts it
into cycles by those stamps alone, so a bag processed offline and the same bag played into the
live node give the same cycles, hence the same costmap:

- a cycle ends at each LiDAR scan: it holds the scan, every odometry pose up to the first pose
  stamped at or after the scan (so the scan can be placed by interpolation) and every IMU sample
  up to that pose;
- a scan waits until that pose and the IMU up to it have arrived (each topic arrives in order,
  so then nothing earlier is missing), or until another stream is `scan_wait_s` past it (a
  stream has stopped: the scan goes on without it, counted);
- with no scan for `idle_cycle_s` of stamp time (a LiDAR dropout), a cycle of poses and IMU
  alone runs, so the supervision keeps pairing;
- a stamp more than `max_clock_jump_s` before or after its stream's latest is a clock jump (a
  bag looped, a clock restarted or stepped, a long recording gap): everything pending is flushed
  as cycles and the streams start afresh (counted as "clock_jump");
- a message stamped before the last cycle's end is late: it goes into the next cycle (counted);
- a scan stamped as one already taken (a driver that republished it) is dropped, counted as
  "duplicate_scan";
- the buffers are bounded (`max_pending_s`, `max_pending_scans`): the oldest is dropped, counted.

`PoseGate` drops an odometry pose that a motion bound rules out (a glitch), and follows a
relocalisation once `RELOCALISE_AFTER` poses in a row agree on the new place.

`FrameTree` resolves the base -> LiDAR extrinsic from tf messages (static and dynamic edges,
chains of them), without ROS.

Only core types here: no ROS, no rosbags, no pipeline.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from arte.core.errors import ConfigError
from arte.core.poses import PoseBuffer
from arte.core.types import FIXED_FRAMES, MAX_COORD_M, ImuBatch, PointCloud, Pose

MAX_PENDING_SCANS = 1000
"""Most scans `StreamConfig.max_pending_scans` may hold (a scan can be megabytes)."""


@dataclass(frozen=True, slots=True)
class StreamConfig:
    """How `CycleAssembler` cuts streams into cycles (see the module docstring).

    Attributes:
        scan_wait_s: most stamp time a scan waits, behind the newest stream, for its odometry
            and IMU.
        idle_cycle_s: with no scan for this long (stamp time), a cycle without a scan runs.
            Both are well above the topics' arrival jitter, so that the live node cuts the
            same cycles as the bag (a large cloud arrives late under load: docs/arte.md, "Why
            the loop's defaults").
        max_clock_jump_s: a stamp this far before or after its stream's latest is a clock
            jump.
        max_pending_s: poses and IMU samples older than this behind the newest stamp are
            dropped from the buffers (counted): bounded memory when a stream never comes.
        max_pending_scans: scans waiting at most; the oldest beyond is dropped (counted).
        gap_s: a stream silent for this long (stamp time) between two messages is a gap,
            counted as "gap_<kind>" (a dropout, a bag cut).

    Checked (ConfigError naming the field and value): the times finite, > 0 and bounded
    (scan_wait_s <= 60 s and <= max_pending_s, the others <= 1 h, max_clock_jump_s <= 1 day),
    max_pending_scans an int in 1..MAX_PENDING_SCANS.
    """

    scan_wait_s: float = 1.0
    idle_cycle_s: float = 1.5
    max_clock_jump_s: float = 5.0
    max_pending_s: float = 10.0
    max_pending_scans: int = 20
    gap_s: float = 1.0

    def __post_init__(self) -> None:
        highs = {
            "scan_wait_s": 60.0,
            "idle_cycle_s": 3600.0,
            "max_clock_jump_s": 86400.0,
            "max_pending_s": 3600.0,
            "gap_s": 3600.0,
        }
        for name, high in highs.items():
            v = getattr(self, name)
            if not (
                isinstance(v, int | float)
                and not isinstance(v, bool)
                and math.isfinite(v)
                and 0 < v <= high
            ):
                raise ConfigError(
                    f"StreamConfig.{name} must be a finite number > 0 and <= {high:g}, got {v!r}"
                )
        n = self.max_pending_scans
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_PENDING_SCANS):
            raise ConfigError(
                f"StreamConfig.max_pending_scans must be an int in 1..{MAX_PENDING_SCANS}, "
                f"got {n!r}"
            )
        if self.scan_wait_s > self.max_pending_s:
            raise ConfigError(
                f"StreamConfig.scan_wait_s {self.scan_wait_s!r} is more than max_pending_s "
                f"{self.max_pending_s!r}: a waiting scan's poses would be dropped first"
            )


class Cycle(NamedTuple):
    """The arguments of one `Arte.process` call.

    Attributes:
        poses: odometry poses (odom frame), oldest first.
        imu: IMU samples (body frame), oldest first; None if none.
        scan: the LiDAR scan, or None (a cycle without a scan).
        extrinsic: the base -> LiDAR pose at the scan's stamp, or None (the configured mount).
        end_s: the stamp the cycle runs up to.
    """

    poses: list[Pose]
    imu: ImuBatch | None
    scan: PointCloud | None
    extrinsic: Pose | None
    end_s: float


class FrameTree:
    """Transforms between frames from tf messages: static edges, and dynamic edges kept as
    their latest `keep` stamped values. `lookup(a, b, t)` gives the pose of frame b in frame
    a, walking both frames up to a common ancestor; a dynamic edge takes its latest value
    stamped at or before t (or its earliest, if none is)."""

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self._static: dict[str, tuple[str, Pose]] = {}  # child -> (parent, parent_T_child)
        self._dynamic: dict[str, tuple[str, PoseBuffer]] = {}

    def add(self, parent: str, child: str, pose: Pose, static: bool) -> None:
        """Record parent_T_child (a tf message's transform)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        if static:
            self._static[child] = (parent, pose)
            self._dynamic.pop(child, None)
            return
        if child in self._static:
            return  # a static edge wins: tf gives a child one parent
        entry = self._dynamic.get(child)
        if entry is None or entry[0] != parent:
            entry = (parent, PoseBuffer(keep=self.keep))
            self._dynamic[child] = entry
        entry[1].add(pose)

    def clear_dynamic(self) -> None:
        """Forget the dynamic edges (after a clock jump their stamps mean nothing)."""
        self._dynamic.clear()

    def _edge(self, child: str, stamp_s: float) -> tuple[str, Pose] | None:
        if child in self._static:
            return self._static[child]
        entry = self._dynamic.get(child)
        if entry is None:
            return None
        parent, poses = entry
        pose = poses.latest_at(stamp_s)
        assert pose is not None  # an edge holds at least the pose that made it
        return parent, pose

    def _chain(self, frame: str, stamp_s: float) -> list[tuple[str, Pose]]:
        """[(frame, identity), (parent, parent_T_frame), ...] up to the root (root_T_frame
        accumulates along it)."""
        out = [(frame, Pose((0.0, 0.0, 0.0)))]
        seen = {frame}
        acc = out[0][1]
        while True:
            edge = self._edge(frame, stamp_s)
            if edge is None:
                return out
            parent, p_T_f = edge
            if parent in seen:  # a loop in the tree: stop there
                return out
            acc = p_T_f.compose(acc)
            out.append((parent, acc))
            seen.add(parent)
            frame = parent

    def lookup(self, target: str, source: str, stamp_s: float) -> Pose | None:
        """target_T_source (the pose of `source` in `target`), or None if not connected."""
        target, source = target.lstrip("/"), source.lstrip("/")
        up_s = dict(self._chain(source, stamp_s))  # ancestor -> ancestor_T_source
        for frame, f_T_target in self._chain(target, stamp_s):
            if frame in up_s:
                p = f_T_target.inverse().compose(up_s[frame])
                return Pose(p.position, p.orientation, 0.0)
        return None


RELOCALISE_AFTER = 5
"""Odometry poses in a row that `PoseGate` drops, each ruled out by the motion bound from the
last pose it took but agreeing with the one before it, after which the next such pose is taken:
the odometry relocalised (its frame moved), it did not glitch. 5 poses are 0.1 s of a 50 Hz
odometry (RELLIS-3D's, the simulator's): a glitch of up to 5 poses in a row that agree with
each other is dropped whole, and a real relocalisation costs 0.1 s of poses and one map reset
(the loop's pose jump), never every pose after it."""


@dataclass(slots=True)
class PoseGate:
    """Drops odometry poses that the robot cannot have reached: a pose further from the last
    pose taken than `slack_m + max_speed_mps * dt` (dt the time between them) is an outlier,
    dropped (`accept` False) and not followed. Without it one glitch at 5e6 m (inside
    MAX_COORD_M) made the loop reset the map twice, there and back.

    A run of outliers that agree with each other (each within the bound of the one before) is
    a relocalisation: after `confirm` of them (`RELOCALISE_AFTER`) the next one is taken, and
    the loop then resets its map once (a pose jump). A pose more than `max_dt_s` from the last
    one taken is not judged (a clock step: the assembler's and the loop's business), nor is one
    beyond MAX_COORD_M or not finite (the loop drops those, as "pose_out_of_range").

    The bound is the loop's own (`ArteConfig.max_pose_jump_m` + `max_speed_mps` * dt, by which
    it calls a step a pose jump), so a pose the gate takes is one the loop follows smoothly.

    Attributes:
        dropped: poses dropped; relocalised: relocalisations followed.
    """

    max_speed_mps: float = 5.0
    slack_m: float = 2.0
    max_dt_s: float = 5.0
    confirm: int = RELOCALISE_AFTER
    dropped: int = 0
    relocalised: int = 0
    _last: Pose | None = None
    _held: list[Pose] = field(default_factory=list)

    def _within(self, a: Pose, b: Pose) -> bool:
        (x0, y0, z0), (x1, y1, z1) = a.position, b.position
        step = math.hypot(x1 - x0, y1 - y0, z1 - z0)
        return step <= self.slack_m + self.max_speed_mps * abs(b.stamp_s - a.stamp_s)

    def reset(self) -> None:
        """Forget the last pose (a new clock segment: nothing to compare with)."""
        self._last = None
        self._held.clear()

    def accept(self, pose: Pose) -> bool:
        """Whether to take `pose` (False: an outlier, counted in `dropped`)."""
        if not all(abs(v) <= MAX_COORD_M for v in pose.position):
            return True  # the loop's own check drops it; it is no reference for the next
        last = self._last
        if last is None or abs(pose.stamp_s - last.stamp_s) > self.max_dt_s:
            self._last = pose
            self._held.clear()
            return True
        if self._within(last, pose):
            self._last = pose
            self._held.clear()
            return True
        if self._held and not self._within(self._held[-1], pose):
            self._held.clear()  # the outliers disagree: a glitch, not a new place
        if len(self._held) >= self.confirm:
            self._last = pose
            self._held.clear()
            self.relocalised += 1
            return True
        self._held.append(pose)
        self.dropped += 1
        return False


_KINDS = ("pose", "imu", "scan")


class CycleAssembler:
    """Buffers timestamped poses, IMU samples and scans; `pop()` returns the cycles that are
    complete (see the module docstring). Not thread-safe: one worker feeds and pops it.

    Args:
        config: the cutting rules.
        base_frame: the robot's base frame, for the extrinsic lookup in `frames`.
        frames: tf edges; when given, each scan's extrinsic is base_frame_T_scan.frame at the
            scan's stamp (None, and counted as "no_extrinsic", if not connected yet; a scan
            already in a fixed frame, `FIXED_FRAMES`, needs none).
    """

    def __init__(
        self,
        config: StreamConfig | None = None,
        base_frame: str = "base_link",
        frames: FrameTree | None = None,
    ) -> None:
        self.config = config or StreamConfig()
        self.base_frame = base_frame
        self.frames = frames
        self.counts: Counter[str] = Counter()
        """Events: "late_<kind>", "overflow_<kind>", "gap_<kind>", "clock_jump", "scan_without_odom",
        "scan_without_imu", "no_extrinsic", "idle_cycle", "duplicate_scan"."""
        self.received: Counter[str] = Counter()
        self._reset()

    def _reset(self) -> None:
        self._poses = PoseBuffer()
        self._imu_t: list[float] = []
        self._imu_rows: list[tuple[np.ndarray, np.ndarray]] = []
        self._scan_t: list[float] = []
        self._scans: list[PointCloud] = []
        self._scan_taken_s: float | None = None  # the stamp of the last scan emitted
        self.latest: dict[str, float] = {}
        self.cutoff_s: float | None = None
        self._first_s = math.inf
        self._ready: list[Cycle] = []

    def restart(self) -> None:
        """Start afresh at a new clock segment (flush first: what is pending is dropped): the
        streams, the dynamic tf edges; counted as a "clock_jump"."""
        self._reset()
        if self.frames is not None:
            self.frames.clear_dynamic()
        self.counts["clock_jump"] += 1

    # -- input --------------------------------------------------------------------------------
    def _check_clock(self, kind: str, stamp_s: float) -> None:
        last = self.latest.get(kind)
        jump = self.config.max_clock_jump_s
        if last is not None and not (last - jump <= stamp_s <= last + jump):
            ready = self._ready + self._drain()
            self._reset()
            self._ready = ready
            if self.frames is not None:
                self.frames.clear_dynamic()
            self.counts["clock_jump"] += 1

    def _note(self, kind: str, stamp_s: float) -> None:
        self.received[kind] += 1
        if self._first_s == math.inf:
            self._first_s = stamp_s
        if self.cutoff_s is not None and stamp_s < self.cutoff_s:
            self.counts[f"late_{kind}"] += 1
        last = self.latest.get(kind)
        if last is not None and stamp_s - last > self.config.gap_s:
            self.counts[f"gap_{kind}"] += 1
        self.latest[kind] = max(self.latest.get(kind, -math.inf), stamp_s)

    def push_pose(self, pose: Pose) -> None:
        """One odometry pose (odom frame)."""
        t = pose.stamp_s
        self._check_clock("pose", t)
        self._note("pose", t)
        self._poses.add(pose)
        self._advance()

    def push_imu(self, batch: ImuBatch) -> None:
        """IMU samples (body frame); a ROS Imu message is a batch of one."""
        for k in range(len(batch)):
            t = float(batch.stamps_s[k])
            self._check_clock("imu", t)
            self._note("imu", t)
            i = bisect.bisect_right(self._imu_t, t)
            self._imu_t.insert(i, t)
            self._imu_rows.insert(i, (batch.linear_acceleration[k], batch.angular_velocity[k]))
        self._advance()

    def push_scan(self, scan: PointCloud) -> None:
        """One LiDAR scan (in its sensor frame, or a fixed frame)."""
        t = scan.stamp_s
        self._check_clock("scan", t)
        i = bisect.bisect_right(self._scan_t, t)
        if (i and self._scan_t[i - 1] == t) or t == self._scan_taken_s:
            self.counts["duplicate_scan"] += 1  # the same scan again: one cycle is enough
            return
        self._note("scan", t)
        self._scan_t.insert(i, t)
        self._scans.insert(i, scan)
        while len(self._scans) > self.config.max_pending_scans:
            del self._scan_t[0], self._scans[0]
            self.counts["overflow_scan"] += 1
        self._advance()

    # -- output -------------------------------------------------------------------------------
    def pop(self) -> list[Cycle]:
        """The cycles completed since the last call, oldest first."""
        out, self._ready = self._ready, []
        return out

    def flush(self) -> list[Cycle]:
        """Every pending scan as a cycle, then the poses and IMU left as one more: at the end of
        a bag or on shutdown."""
        out = self.pop() + self._drain()
        return out

    def pending(self) -> dict[str, int]:
        """Messages waiting per stream."""
        return {"pose": len(self._poses), "imu": len(self._imu_t), "scan": len(self._scans)}

    def _drain(self) -> list[Cycle]:
        out = []
        while self._scans:
            t = self._scan_t[0]
            end = self._poses.first_stamp_from(t)
            out.append(self._emit(t if end is None else end, with_scan=True))
        if self._poses or self._imu_t:
            last = self._poses.last
            end = max(([last.stamp_s] if last is not None else []) + self._imu_t[-1:])
            out.append(self._emit(end, with_scan=False))
        return out

    def _advance(self) -> None:
        cfg = self.config
        newest = max(self.latest.values()) if self.latest else -math.inf
        while self._scans:
            t = self._scan_t[0]
            end = self._poses.first_stamp_from(t)
            # an IMU never seen yet counts from the first stamp of any stream
            imu_t = self.latest.get("imu", self._first_s)
            if end is not None:
                if not (imu_t >= end or newest - imu_t > cfg.scan_wait_s):
                    break
                if imu_t < end:
                    self.counts["scan_without_imu"] += 1
                self._ready.append(self._emit(end, with_scan=True))
            elif newest - t > cfg.scan_wait_s:
                self.counts["scan_without_odom"] += 1
                self._ready.append(self._emit(t, with_scan=True))
            else:
                break
        if not self._scans and (self._poses or self._imu_t):
            # cut at stamp boundaries, not at whatever arrived last: the same cycles live
            # and from a bag
            reached = min(self.latest[k] for k in ("pose", "imu") if k in self.latest)
            start = self.cutoff_s
            if start is None:
                first = self._poses.first
                start = min(([first.stamp_s] if first is not None else []) + self._imu_t[:1])
            if reached - start >= cfg.idle_cycle_s:
                self.counts["idle_cycle"] += 1
                self._ready.append(self._emit(start + cfg.idle_cycle_s, with_scan=False))
        self._bound(newest)

    def _bound(self, newest: float) -> None:
        horizon = newest - self.config.max_pending_s
        k = self._poses.drop_before(horizon)
        if k:
            self.counts["overflow_pose"] += k
        k = bisect.bisect_left(self._imu_t, horizon)
        if k:
            del self._imu_t[:k], self._imu_rows[:k]
            self.counts["overflow_imu"] += k

    def _emit(self, end: float, with_scan: bool) -> Cycle:
        poses = self._poses.pop_through(end)
        k = bisect.bisect_right(self._imu_t, end)
        imu = None
        if k:
            acc = np.stack([r[0] for r in self._imu_rows[:k]]).astype(np.float32)
            gyro = np.stack([r[1] for r in self._imu_rows[:k]]).astype(np.float32)
            imu = ImuBatch(np.asarray(self._imu_t[:k], np.float64), acc, gyro)
            del self._imu_t[:k], self._imu_rows[:k]
        scan = extrinsic = None
        if with_scan:
            del self._scan_t[0]
            scan = self._scans.pop(0)
            self._scan_taken_s = scan.stamp_s
            if self.frames is not None and scan.frame not in FIXED_FRAMES:
                extrinsic = self.frames.lookup(self.base_frame, scan.frame, scan.stamp_s)
                if extrinsic is None:
                    self.counts["no_extrinsic"] += 1
        self.cutoff_s = end if self.cutoff_s is None else max(self.cutoff_s, end)
        return Cycle(poses, imu, scan, extrinsic, end)
