"""Drive ARTE in the simulator: a path follower, offline collection, online learning runs."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from arte.core.robot import RobotGeometry
from arte.core.types import PointCloud, Pose
from arte.core.world import World
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import OfflineModel, train_offline
from arte.supervision.generator import Sample

XY = tuple[float, float]

ROAM_GOAL_RADIUS_M = 0.05
"""Goal radius while roaming: the tours pass the goal, and must not end there."""


def robot_geometry(world: World) -> RobotGeometry:
    """The core RobotGeometry of a simulated robot (wheel layout, LiDAR mount, body box)."""
    return world.robot.geometry()


@dataclass(slots=True)
class PurePursuit:
    """Follows a polyline at a constant speed (pure pursuit, lookahead `lookahead_m`).

    Turns in place first when the path lies behind the robot (more than `turn_in_place_rad`).
    """

    path: Sequence[XY]
    speed_mps: float = 0.8
    lookahead_m: float = 1.2
    goal_tolerance_m: float = 0.6
    turn_in_place_rad: float = 1.2
    _seg: int = field(default=0)

    def command(self, pose: Pose) -> tuple[float, float] | None:
        """(v, omega) towards the path, or None at its end."""
        x, y, _ = pose.position
        pts = np.asarray(self.path, np.float64)
        # Advance along the segments while the robot is past their ends (or at their ends).
        while self._seg < len(pts) - 2:
            a, b = pts[self._seg], pts[self._seg + 1]
            ab = b - a
            t = float(np.dot([x - a[0], y - a[1]], ab) / max(np.dot(ab, ab), 1e-9))
            near_end = math.hypot(b[0] - x, b[1] - y) < self.goal_tolerance_m
            if t < 1.0 and not near_end:
                break
            self._seg += 1
        last = self._seg >= len(pts) - 2
        if last and math.hypot(pts[-1, 0] - x, pts[-1, 1] - y) < self.goal_tolerance_m:
            return None
        target = None
        for k in range(self._seg, len(pts) - 1):
            a, b = pts[k], pts[k + 1]
            for s in np.linspace(0.0, 1.0, 21):
                p = a + s * (b - a)
                if math.hypot(p[0] - x, p[1] - y) >= self.lookahead_m:
                    ab = b - a
                    proj = float(np.dot([x - a[0], y - a[1]], ab) / max(np.dot(ab, ab), 1e-9))
                    if k > self._seg or s >= proj:
                        target = p
                        break
            if target is not None:
                break
        if target is None:
            target = pts[-1]
        yaw = pose.yaw_rad
        alpha = math.atan2(target[1] - y, target[0] - x) - yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        if abs(alpha) > self.turn_in_place_rad:
            return 0.0, math.copysign(0.8, alpha)
        dist = max(math.hypot(target[0] - x, target[1] - y), 1e-3)
        omega = 2.0 * self.speed_mps * math.sin(alpha) / dist
        return self.speed_mps, omega


@dataclass(slots=True)
class DriveLog:
    """What one drive recorded."""

    samples: list[Sample] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)  # truth (world frame): for scoring only
    odom: list[Pose] = field(default_factory=list)  # what ARTE got (odom frame)
    odom_to_world: list[Pose] = field(default_factory=list)  # truth: for scoring only
    losses: list[float] = field(default_factory=list)
    entropies: list[float] = field(default_factory=list)
    reason: str | None = None
    sim_time_s: float = 0.0


def drive(
    world: World,
    arte: Arte,
    path: Sequence[XY],
    speed_mps: float = 0.8,
    max_samples: int | None = None,
    max_time_s: float = 600.0,
    learn: bool = True,
    progress: Callable[[int], None] | None = None,
    on_scan: Callable[[PointCloud], object] | None = None,
    on_cycle: Callable[[list[Sample]], object] | None = None,
    record: bool = True,
    costmap: bool = True,
) -> DriveLog:
    """Follow `path` in `world`, feeding ARTE every control period; stop at the path's end,
    at `max_samples` samples, at `max_time_s` simulated seconds, or when the episode ends.

    The scripted driver follows the world-frame path on the true pose (a person driving the
    tour); ARTE gets only what a robot has: odometry, IMU, the scan in the LiDAR frame and the
    base -> LiDAR extrinsic. `on_scan` gets every scan as ARTE placed it (odom frame,
    self-filtered), e.g. for a global map; `on_cycle` the samples of every cycle (often none),
    to replay the stream into other learners with the live loop's batching. `record=False`
    keeps nothing per cycle in the log (hours-long runs: only its reason and time);
    `costmap=False` skips the costmap's refresh (a tour that only collects samples)."""
    log = DriveLog()
    follower = PurePursuit(path, speed_mps)
    out = None
    pose = world.pose
    extrinsic = world.lidar_extrinsic
    while True:
        cmd = follower.command(pose)
        if cmd is None:
            log.reason = "path_end"
            break
        out = world.step(cmd)
        pose = out.true_pose
        before = arte.samples_seen
        scans_before = arte.scans
        res = arte.process(
            pose=out.odom_poses,
            imu=out.imu,
            scan=out.scan,
            extrinsic=extrinsic,
            learn=learn,
            refresh_costmap=costmap,
        )
        if record:
            log.poses.append(out.true_pose)
            log.odom.append(out.odom)
            log.odom_to_world.append(world.odom_to_world())
        if on_scan is not None and arte.scans > scans_before and arte.last_scan_map is not None:
            on_scan(arte.last_scan_map)
        if res.step is not None and record:
            log.losses.append(res.step.loss)
            log.entropies.append(res.step.entropy)
        new = arte.recent_samples(arte.samples_seen - before) if arte.samples_seen > before else []
        if on_cycle is not None:
            on_cycle(new)
        if new:
            if record:
                log.samples.extend(new)
            if progress is not None:
                progress(arte.samples_seen)
        if out.done:
            log.reason = out.reason
            break
        if max_samples is not None and arte.samples_seen >= max_samples:
            log.reason = "samples"
            break
        if out.time_s > max_time_s:
            log.reason = "time"
            break
    log.sim_time_s = out.time_s if out is not None else 0.0
    return log


def roam_path(world: World) -> list[XY]:
    """A tour through every band of the environment: the reference routes one after another,
    back and forth (the scripted driver of the offline collection)."""
    routes = world.routes
    north, direct, south = routes["north"], routes["direct"], routes["south"]
    path: list[XY] = [*north, *reversed(direct), *south, *reversed(north)]
    dedup = [path[0]]
    for p in path[1:]:
        if math.hypot(p[0] - dedup[-1][0], p[1] - dedup[-1][1]) > 1e-6:
            dedup.append(p)
    return dedup


def collect_offline(
    env: str | World,
    samples: int = 500,
    seed: int = 0,
    config: ArteConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[list[Sample], Arte]:
    """Roam the offline condition of `env` (a name, or a World to roam as it is) and collect
    `samples` self-supervised samples."""
    from arte.sim import make_world

    world: World = (
        make_world(env, "offline", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
        if isinstance(env, str)
        else env
    )
    cfg = config or ArteConfig()
    cfg = replace(cfg, method="mean", robot=robot_geometry(world))
    configure_threads(cfg)
    arte = Arte(cfg)
    path = roam_path(world)
    out: list[Sample] = []
    for _ in range(4):  # tour again (the other way) until enough samples
        log = drive(
            world, arte, path, max_samples=samples, learn=False, progress=progress, costmap=False
        )
        out.extend(log.samples)
        if len(out) >= samples or log.reason not in ("path_end",):
            break
        path = list(reversed(path))
    return out[:samples], arte


def offline_model(
    env: str,
    samples: int = 500,
    seed: int = 0,
    config: ArteConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[OfflineModel, list[Sample]]:
    """Collect the offline data of `env` and train the Off model on it."""
    data, _ = collect_offline(env, samples, seed, config, progress)
    return train_offline(data, config), data
