"""The live ROS1 node: topics in, costmap, uncertainty and diagnostics out.

Threads: rospy's callbacks only append the message to a bounded queue (scans keep the latest
`scan_queue`; the oldest beyond is dropped and counted) and note the time. One worker thread
drains the queues, converts the messages (`arte.io.feed`, the same code as `arte bag
process`), runs `Arte.process` on each completed cycle, and publishes. A slow cycle delays
the worker, never a callback. A service call (`~save_state`, std_srvs/Trigger) and the
shutdown save the state; the node resumes from it on start.

With `~plan/enabled` the node also plans (`PlanSettings`, off by default): a goal on
`/move_base_simple/goal` (geometry_msgs/PoseStamped, in the odometry frame) starts an
`arte.runners.drive.Drive` (the costmap joined to the planner, as the simulator episode plans),
each new costmap is fused into its global costmap, and after each cycle the worker publishes
RRTx's path on `~path` (nav_msgs/Path) when it replanned and, with `~plan/cmd_vel`, MPPI's
command on `cmd_vel` (geometry_msgs/Twist). At the goal (within `goal_radius_m`) it publishes a
zero Twist and drops the goal.

Every setting is a ROS parameter in the node's private namespace, laid out as `NodeSettings`
(`~topics/points`, `~arte/method`, `~arte/ocl/lr`, ...), over an optional YAML file of the same
layout.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import math
import threading
import time
import traceback
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError
from arte.core.limits import MAX_DURATION_S, check_int, check_number
from arte.core.settings import to_mapping
from arte.io.feed import KINDS, MessageFeeder, Topics, counts_of
from arte.io.stream import Cycle, PoseGate, StreamConfig
from arte.pipeline import Arte, ArteConfig, configure_threads, load_offline, method
from arte.ros._rospy import ros_module
from arte.ros.plan import GoalPlanner, PlanSettings

log = logging.getLogger("arte.ros")


@dataclass(frozen=True, slots=True)
class NodeSettings:
    """What the node reads, writes and runs (each one a ROS parameter, see the module doc).

    Attributes:
        topics: the input topics (RELLIS-3D's names by default).
        base_frame: the robot's base frame; the scan's extrinsic is base_frame -> the cloud's
            frame, from /tf and /tf_static (default: `arte.robot.lidar_xyz_m` until tf has it).
        odom_frame: the frame of the odometry and of the published grids.
        offline: the Off model file (`arte offline --out`); needed by every method but mean.
        state: the state file: saved on `~save_state` and on shutdown, resumed on start if it
            exists and `resume`; "" keeps no state.
        resume: resume from `state` if the file exists (a file that does not fit is refused,
            and the node does not start: nothing learned is silently lost).
        publish_period_s: the costmap is published at most this often (wall time), and once
            more when the worker goes idle.
        diagnostics_period_s: /diagnostics every this many seconds.
        stale_after_s: a topic silent this long (wall time) is reported stale (WARN).
        idle_flush_s: with no message for this long, the cycles still waiting are run (the
            end of a bag played into the node).
        scan_queue: scans waiting for the worker at most (the latest kept).
        message_queue: poses, IMU and tf messages waiting at most, per topic.
        rerun: an .rrd file to log points, costmap, uncertainty and trajectory to ("" none).
        stream: how messages are cut into cycles.
        arte: the ARTE loop's settings.
        plan: planning to a goal (off by default).
    """

    topics: Topics = field(default_factory=Topics)
    base_frame: str = "base_link"
    odom_frame: str = "odom"
    offline: str = ""
    state: str = ""
    resume: bool = True
    publish_period_s: float = 0.5
    diagnostics_period_s: float = 1.0
    stale_after_s: float = 1.0
    idle_flush_s: float = 2.0
    scan_queue: int = 2
    message_queue: int = 20000
    rerun: str = ""
    stream: StreamConfig = field(default_factory=StreamConfig)
    arte: ArteConfig = field(default_factory=ArteConfig)
    plan: PlanSettings = field(default_factory=PlanSettings)

    def __post_init__(self) -> None:
        for name in ("publish_period_s", "diagnostics_period_s", "stale_after_s", "idle_flush_s"):
            v = getattr(self, name)
            if not v > 0:
                raise ConfigError(f"NodeSettings.{name} must be > 0, got {v!r}")
        for name in ("scan_queue", "message_queue"):
            if getattr(self, name) < 1:
                raise ConfigError(f"NodeSettings.{name} must be >= 1, got {getattr(self, name)}")
        # Limits (docs/settings.md): periods finite, at most a day; at most 1000 scans and
        # 10**6 messages a topic waiting (a scan is megabytes, a message kilobytes)
        for name in ("publish_period_s", "diagnostics_period_s", "stale_after_s", "idle_flush_s"):
            check_number("NodeSettings", name, getattr(self, name), lo=0, lo_open=True,
                         hi=MAX_DURATION_S)  # fmt: skip
        check_int("NodeSettings", "scan_queue", self.scan_queue, 1, 1000)
        check_int("NodeSettings", "message_queue", self.message_queue, 1, 10**6)


def _stamp_key(item: tuple[str, Any]) -> float:
    """The header stamp of a queued message (a tf message: its first transform's), in s."""
    kind, msg = item
    try:
        header = msg.transforms[0].header if kind in ("tf", "tf_static") else msg.header
        return float(header.stamp.secs) + 1e-9 * float(header.stamp.nsecs)
    except (AttributeError, IndexError, TypeError):
        return -math.inf


def occupancy_grids(costmap: Costmap) -> tuple[np.ndarray, np.ndarray]:
    """(cost, uncertainty) as nav_msgs/OccupancyGrid data, (H, W) int8: 0-99 free cells scaled,
    100 lethal, -1 unknown."""
    cost = costmap.to_occupancy()
    unc = np.rint(np.clip(costmap.uncertainty, 0.0, 1.0) * 99).astype(np.int8)
    unc[costmap.unknown] = -1
    unc[costmap.lethal] = 100
    return cost, unc


class ArteNode:
    """ARTE on live topics (see the module docstring). `rospy.init_node` must have run.

    Args:
        settings: the node's settings.
    """

    def __init__(self, settings: NodeSettings) -> None:
        self.settings = s = settings
        self.rospy = ros_module("rospy")
        cfg = s.arte
        needs_offline = method(cfg.method).needs_offline
        if needs_offline and not s.offline:
            raise ConfigError(
                f"method {cfg.method!r} needs the Off model: set ~offline to the file "
                f"`arte offline --out` wrote (or ~arte/method to mean)"
            )
        configure_threads(cfg)
        offline = load_offline(s.offline) if needs_offline else None
        self.arte = Arte(cfg, offline)
        self.resumed = False
        if s.state and s.resume and Path(s.state).exists():
            self.arte.load(s.state)  # validated whole before anything changes
            self.resumed = True
        # the odometry gate of `arte bag process` (the loop's motion bound): one path
        gate = PoseGate(cfg.max_speed_mps, cfg.max_pose_jump_m, cfg.max_clock_jump_s)
        self.feeder = MessageFeeder(s.base_frame, s.stream, gate=gate)
        self._lock = threading.Lock()  # the queues
        self._wake = threading.Condition(self._lock)
        self._arte_lock = threading.Lock()  # the loop's state (worker vs. the save service)
        self._queues: dict[str, deque[Any]] = {
            k: deque(maxlen=s.scan_queue if k == "points" else s.message_queue) for k in KINDS
        }
        self.queue_dropped: Counter[str] = Counter()
        self.last_message: dict[str, float] = {}
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self.cycles = 0
        self.errors = 0
        self.last_loss = float("nan")
        self.last_cycle_end_s = 0.0
        self._published_version = -1
        self._version = 0
        self._last_publish = 0.0
        self._last_diag = 0.0
        self._cycles_at_diag = 0
        self._last_input = time.monotonic()
        self._flushed = True
        self.publish_count = 0
        self.planner = (
            GoalPlanner(s.plan, s.odom_frame, self.arte, self.rospy) if s.plan.enabled else None
        )
        self.rerun = None
        if s.rerun:
            from arte.io.rerun_log import RerunLog

            self.rerun = RerunLog(s.rerun, application_id="arte-node")

    # -- ROS wiring -------------------------------------------------------------------------
    def start(self) -> None:
        """Subscribe, advertise, and start the worker."""
        rospy = self.rospy
        sensor_msgs = ros_module("sensor_msgs.msg")
        nav_msgs = ros_module("nav_msgs.msg")
        tf2_msgs = ros_module("tf2_msgs.msg")
        diagnostic_msgs = ros_module("diagnostic_msgs.msg")
        std_srvs = ros_module("std_srvs.srv")
        self._nav_msgs = nav_msgs
        self._diag_msgs = diagnostic_msgs
        t = self.settings.topics
        types = {
            "points": (t.points, sensor_msgs.PointCloud2),
            "imu": (t.imu, sensor_msgs.Imu),
            "odom": (t.odom, nav_msgs.Odometry),
            "tf": (t.tf, tf2_msgs.TFMessage),
            "tf_static": (t.tf_static, tf2_msgs.TFMessage),
        }
        self.pub_cost = rospy.Publisher(
            "~costmap", nav_msgs.OccupancyGrid, queue_size=1, latch=True
        )
        self.pub_unc = rospy.Publisher(
            "~uncertainty", nav_msgs.OccupancyGrid, queue_size=1, latch=True
        )
        self.pub_diag = rospy.Publisher(
            "/diagnostics", diagnostic_msgs.DiagnosticArray, queue_size=10
        )
        self.srv_save = rospy.Service("~save_state", std_srvs.Trigger, self._on_save)
        self._trigger_response = std_srvs.TriggerResponse
        self._subs = [
            rospy.Subscriber(topic, cls, self._callback(kind), queue_size=1000, tcp_nodelay=True)
            for kind, (topic, cls) in types.items()
        ]
        if self.planner is not None:
            self.planner.start()
        self._worker = threading.Thread(target=self._run, name="arte-worker", daemon=True)
        self._worker.start()
        rospy.loginfo(
            "arte: %s on %s, %s, %s%s",
            self.arte.config.method, t.points, t.imu, t.odom,
            f"; resumed from {self.settings.state}" if self.resumed else "",
        )  # fmt: skip

    def _callback(self, kind: str) -> Any:
        queue = self._queues[kind]

        def on_message(msg: object) -> None:
            with self._wake:
                if len(queue) == queue.maxlen:
                    self.queue_dropped[kind] += 1
                queue.append(msg)
                self.last_message[kind] = time.monotonic()
                self._wake.notify()

        return on_message

    def _on_save(self, _request: object) -> object:
        try:
            path = self.save()
        except Exception as exc:  # the service answers; the node keeps running
            return self._trigger_response(success=False, message=f"not saved: {exc}")
        return self._trigger_response(success=True, message=f"saved {path}")

    def save(self) -> Path:
        """Write the state file (between two cycles)."""
        if not self.settings.state:
            raise ConfigError("no ~state file is set")
        with self._arte_lock:
            return self.arte.save(self.settings.state, include_map=True)

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop the worker: the waiting cycles run, the last costmap is published, the state
        saved."""
        self._stop.set()
        with self._wake:
            self._wake.notify()
        if self._worker is not None:
            self._worker.join(timeout_s)
        if self.settings.state:
            try:
                path = self.save()
                log.info("arte: state saved to %s", path)
            except Exception as exc:
                log.error("arte: state NOT saved: %s", exc)
        if self.rerun is not None:
            self.rerun.close()
        self.arte.close()

    # -- the worker -------------------------------------------------------------------------
    def _take(self) -> list[tuple[str, object]]:
        with self._wake:
            if not any(self._queues.values()) and not self._stop.is_set():
                self._wake.wait(0.05)
            runs = []
            for kind, q in self._queues.items():
                runs.append([(kind, m) for m in q])
                q.clear()
        # in stamp order across the topics, as a bag is: after a stall of the worker (the
        # first cycle compiles the map kernels) a batch holds seconds of every topic, and fed
        # topic by topic it would cut other cycles than the bag's
        return list(heapq.merge(*runs, key=_stamp_key))

    def _run(self) -> None:
        configure_threads(self.arte.config)  # numba's thread count is per thread
        while True:
            items = self._take()
            now = time.monotonic()
            if items:
                self._last_input = now
                self._flushed = False
                self._process(self.feeder.feed_all(items))
            elif not self._flushed and (
                now - self._last_input > self.settings.idle_flush_s or self._stop.is_set()
            ):
                self._process(self.feeder.flush())
                self._flushed = True
            self._maybe_publish(now, idle=not items)
            if now - self._last_diag >= self.settings.diagnostics_period_s:
                self._publish_diagnostics(now)
            if self._stop.is_set() and self._flushed and not any(self._queues.values()):
                self._maybe_publish(time.monotonic(), idle=True)
                return

    def _process(self, cycles: list[Cycle]) -> None:
        for c in cycles:
            try:
                with self._arte_lock:
                    res = self.arte.process(c.poses, c.imu, c.scan, c.extrinsic)
            except Exception:
                self.errors += 1
                self.rospy.logerr("arte: a cycle failed:\n%s", traceback.format_exc())
                continue
            self.cycles += 1
            self.last_cycle_end_s = c.end_s
            if res.step is not None:
                self.last_loss = float(res.step.loss)
            if res.costmap_updated:
                self._version += 1
            if self.rerun is not None:
                self._log_rerun(c, res.costmap_updated)
            if self.planner is not None:
                self.planner.after_cycle(c, res)

    def _log_rerun(self, c: Cycle, updated: bool) -> None:
        assert self.rerun is not None
        scan = self.arte.last_scan_map if c.scan is not None else None
        cm = self.arte.costmap if updated else None
        self.rerun.cycle(c.end_s, c.poses[-1] if c.poses else None, scan, cm)

    def _maybe_publish(self, now: float, idle: bool) -> None:
        if self._version == self._published_version or self.arte.costmap is None:
            return
        if not idle and now - self._last_publish < self.settings.publish_period_s:
            return
        self.publish()
        self._last_publish = now

    def publish(self) -> None:
        """Publish the latest costmap and uncertainty now."""
        rospy, nav = self.rospy, self._nav_msgs
        with self._arte_lock:
            cm = self.arte.costmap
            version = self._version
        if cm is None:
            return
        cost, unc = occupancy_grids(cm)
        stamp = rospy.Time.from_sec(max(self.last_cycle_end_s, 0.0))
        for pub, grid in ((self.pub_cost, cost), (self.pub_unc, unc)):
            msg = nav.OccupancyGrid()
            msg.header.stamp = stamp
            msg.header.frame_id = self.settings.odom_frame
            msg.info.map_load_time = stamp
            msg.info.resolution = float(cm.spec.resolution_m)
            msg.info.height, msg.info.width = (int(v) for v in cm.spec.shape)
            msg.info.origin.position.x = float(cm.spec.origin_xy[0])
            msg.info.origin.position.y = float(cm.spec.origin_xy[1])
            msg.info.origin.orientation.w = 1.0
            msg.data = grid.ravel().tolist()
            pub.publish(msg)
        self._published_version = version
        self.publish_count += 1

    def status(self, now: float | None = None) -> tuple[int, str, dict[str, str]]:
        """(level 0 OK / 1 WARN / 2 ERROR, message, values) of the diagnostics."""
        now = time.monotonic() if now is None else now
        a = self.arte
        stale = [
            k
            for k in ("points", "imu", "odom")
            if now - self.last_message.get(k, -1e9) > self.settings.stale_after_s
        ]
        dt = max(now - self._last_diag, 1e-9)
        rate = (self.cycles - self._cycles_at_diag) / dt if self._last_diag else 0.0
        p95 = a.stage_percentiles(95.0).get("cycle", float("nan"))
        events = self.feeder.events()
        values: dict[str, Any] = {
            "method": a.config.method,
            "cycles": self.cycles,
            "cycle_rate_hz": f"{rate:.2f}",
            "cycle_p95_ms": f"{p95:.1f}",
            "scans": a.scans,
            "scans_unplaced": a.scans_unplaced,
            "samples": a.samples_seen,
            "learning_steps": a.step_count,
            "loss": f"{self.last_loss:.4f}",
            "pending_samples": a.pending_samples,
            "resets": sum(a.time_resets.values()) + events.get("clock_jump", 0),
            "errors": self.errors,
            "published": self.publish_count,
            "resumed": self.resumed,
            "stale": ",".join(stale) or "none",
        }
        if self.planner is not None:
            values.update(self.planner.values())
        for k, v in self.queue_dropped.items():
            values[f"dropped_queue_{k}"] = v
        for k, v in sorted(events.items()):
            values[k] = v
        for k, v in a.dropped.items():
            values[f"dropped_{k}"] = v
        for k, v in self.feeder.fed.items():
            values[f"received_{k}"] = v
        if self.errors:
            level, message = 2, f"{self.errors} cycles failed"
        elif stale:
            level, message = 1, f"no {', '.join(stale)} for > {self.settings.stale_after_s:g} s"
        else:
            level, message = 0, f"{rate:.1f} cycles/s"
        return level, message, {k: str(v) for k, v in values.items()}

    def _publish_diagnostics(self, now: float) -> None:
        d = self._diag_msgs
        level, message, values = self.status(now)
        self._last_diag, self._cycles_at_diag = now, self.cycles
        st = d.DiagnosticStatus(
            level=level, name="arte: traversability", message=message, hardware_id="arte"
        )
        st.values = [d.KeyValue(key=k, value=v) for k, v in values.items()]
        arr = d.DiagnosticArray(status=[st])
        arr.header.stamp = self.rospy.Time.now()
        with contextlib.suppress(Exception):  # the master may be gone at shutdown
            self.pub_diag.publish(arr)
        if level:
            log.warning("arte: %s (%s)", message, counts_of(self.feeder.events()))


def settings_dump(settings: NodeSettings) -> dict[str, Any]:
    """The resolved settings, as the node puts them back on the parameter server (`~resolved`):
    a setting that is None (none given: `plan/navigator/planner/boundary_xy`, ...) is left out,
    since the parameter server's XML-RPC has no None."""
    return _without_none(to_mapping(settings))


def _without_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_without_none(v) for v in value]
    return value
