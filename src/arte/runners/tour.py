"""Drive ARTE in the simulator: a path follower, offline collection, online learning runs."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from arte.core.robot import RobotGeometry
from arte.core.threads import sharing_cores
from arte.core.types import PointCloud, Pose
from arte.core.world import World
from arte.mapping.gridmap import GridMap
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import OfflineModel, train_offline
from arte.supervision.generator import Sample
from arte.sweep.records import Record

XY = tuple[float, float]

ROAM_GOAL_RADIUS_M = 0.05
"""Goal radius while roaming: the tours pass the goal, and must not end there."""


def robot_geometry(world: World) -> RobotGeometry:
    """The core RobotGeometry of a simulated robot (wheel layout, LiDAR mount, body box)."""
    return world.robot.geometry()


STILL_M = 0.02
"""A period in which the base moved less than this (and turned less than `STILL_RAD`) while
commanded counts as standing still (the recovery's trigger)."""
STILL_RAD = 0.01


@dataclass(slots=True)
class PurePursuit:
    """Follows a polyline at a constant speed (pure pursuit, lookahead `lookahead_m`).

    Turns in place first when the path lies behind the robot (more than `turn_in_place_rad`).

    Given the time (`command(pose, time_s)`), it also recovers as a person driving a tour
    would: after `recover_after_s` of standing still while commanded (wedged on a stone, wheels
    spinning in mud; under the simulator's 4 s `stuck` end) it backs up for `backup_s` at
    `backup_mps`, turning one way then the other on alternate tries, and drives on; after
    `skip_after` tries on one waypoint, or `max_turn_s` turning in place towards it (the
    path's next leg lies behind a corner the robot cannot reach), it skips that waypoint.
    `recoveries` and `skipped` count both.
    """

    path: Sequence[XY]
    speed_mps: float = 0.8
    lookahead_m: float = 1.2
    goal_tolerance_m: float = 0.6
    turn_in_place_rad: float = 1.2
    recover_after_s: float = 1.5
    backup_s: float = 1.5
    backup_mps: float = 0.4
    skip_after: int = 3
    max_turn_s: float = 8.0
    recoveries: int = 0
    skipped: int = 0
    _seg: int = field(default=0)
    _last: tuple[float, float, float, float] | None = field(default=None)
    _still_s: float = field(default=0.0)
    _backup_until: float = field(default=-1.0)
    _tries: int = field(default=0)
    _turn_s: float = field(default=0.0)
    _dt: float = field(default=0.0)

    @property
    def segment(self) -> int:
        """The index of the path segment being followed (its start waypoint)."""
        return self._seg

    def _skip(self) -> None:
        self._seg += 1
        self.skipped += 1
        self._tries = 0
        self._turn_s = 0.0

    def _recovery(self, pose: Pose, time_s: float | None) -> tuple[float, float] | None:
        """The backing-up command while a recovery lasts, else None (and the still-time kept)."""
        if time_s is None:
            return None
        x, y, _ = pose.position
        yaw = pose.yaw_rad
        if time_s < self._backup_until:
            self._last = (time_s, x, y, yaw)
            turn = 0.5 if self._tries % 2 else -0.5
            return -self.backup_mps, turn
        if self._last is not None:
            dt = time_s - self._last[0]
            self._dt = dt
            moved = math.hypot(x - self._last[1], y - self._last[2])
            turned = abs(math.atan2(math.sin(yaw - self._last[3]), math.cos(yaw - self._last[3])))
            scale = max(dt / 0.05, 1.0)  # the thresholds are per 50 ms control period
            still = moved < STILL_M * scale and turned < STILL_RAD * scale
            self._still_s = self._still_s + dt if still else 0.0
        self._last = (time_s, x, y, yaw)
        if self._still_s >= self.recover_after_s:
            self._still_s = 0.0
            self.recoveries += 1
            self._tries += 1
            if self._tries > self.skip_after and self._seg < len(self.path) - 2:
                self._skip()
            self._backup_until = time_s + self.backup_s
            return -self.backup_mps, (0.5 if self._tries % 2 else -0.5)
        return None

    def command(self, pose: Pose, time_s: float | None = None) -> tuple[float, float] | None:
        """(v, omega) towards the path, or None at its end. `time_s` (the pose's time) turns
        the recovery on (the class docstring)."""
        backing = self._recovery(pose, time_s)
        if backing is not None:
            return backing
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
            self._tries = 0
            self._turn_s = 0.0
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
            if time_s is not None:
                self._turn_s += self._dt
                if self._turn_s > self.max_turn_s and not last:
                    self._skip()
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
    recoveries: int = 0  # the scripted driver's back-ups (PurePursuit)
    skipped: int = 0  # waypoints it skipped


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
    time_s = world.time_s
    while True:
        cmd = follower.command(pose, time_s)
        if cmd is None:
            log.reason = "path_end"
            break
        out = world.step(cmd)
        time_s = out.time_s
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
    log.recoveries, log.skipped = follower.recoveries, follower.skipped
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


TOUR_BANDS: dict[str, float] = {"north": 10.0, "direct": 0.0, "south": -10.0}
"""The bands a tour must drive (their centre lines, y in metres): the routes' straight parts,
x from -13 to 13 m (envs.py)."""
DRIVEN_COVERAGE = 0.9
"""A band counts as driven when the tour's poses covered this share of its x range."""


def band_coverage(true_xy: np.ndarray, half_width_m: float = 3.0) -> dict[str, float]:
    """{band: the share of its stretch x in [-12, 12] (0.5 m bins) the poses passed within
    `half_width_m` of its centre line}. `true_xy`: (T, 2) world positions (the truth: scoring
    and the tour's metadata only)."""
    xy = np.asarray(true_xy, np.float64).reshape(-1, 2)
    edges = np.arange(-12.0, 12.0 + 1e-9, 0.5)
    out = {}
    for name, y0 in TOUR_BANDS.items():
        near = np.abs(xy[:, 1] - y0) <= half_width_m
        hit = np.unique(np.digitize(xy[near, 0], edges))
        out[name] = float(np.sum((hit >= 1) & (hit < edges.size)) / (edges.size - 1))
    return out


@dataclass(frozen=True, slots=True)
class TourReport(Record):
    """What a scripted tour drove: each band's coverage, whether it was driven, why not.

    Attributes:
        coverage: {band: share of its stretch driven} (`band_coverage`).
        missing: {band: why it was not driven}, for every band under `DRIVEN_COVERAGE`:
            "sample budget reached first" or the drive's end ("stuck at (x, y)", ...).
        end: the last drive's end reason ("samples", "path_end", "stuck", ...).
        recoveries: the driver's back-ups; skipped: waypoints it skipped.
        samples: samples collected.
    """

    coverage: dict[str, float]
    missing: dict[str, str]
    end: str
    recoveries: int
    skipped: int
    samples: int

    @property
    def complete(self) -> bool:
        """Every band driven."""
        return not self.missing


def collect_tour(
    env: str | World,
    samples: int = 500,
    seed: int = 0,
    config: ArteConfig | None = None,
    progress: Callable[[int], None] | None = None,
    world_map: GridMap | None = None,
) -> tuple[list[Sample], Arte, TourReport]:
    """Roam the offline condition of `env` (a name, or a World to roam as it is) and collect
    `samples` self-supervised samples; with the tour's report (which bands it drove).
    `world_map` (odometry frame), if given, gets every scan the loop placed, with the loop's
    evidence (the scan's rays and the body's footprint): the map the robot keeps of the tour
    (`runners.prior_map`)."""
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
    on_scan = None
    if world_map is not None:
        from arte.runners.prior_map import keep_last_scan

        gmap = world_map

        def on_scan(_scan: PointCloud) -> None:
            keep_last_scan(gmap, arte)  # the scan `drive` hands on is the loop's last

    out: list[Sample] = []
    xy: list[tuple[float, float]] = []
    recoveries = skipped = 0
    end = ""
    for _ in range(4):  # tour again (the other way) until enough samples
        log = drive(
            world, arte, path, max_samples=samples, learn=False, progress=progress,
            costmap=False, on_scan=on_scan,
        )  # fmt: skip
        out.extend(log.samples)
        xy.extend((p.position[0], p.position[1]) for p in log.poses)
        recoveries += log.recoveries
        skipped += log.skipped
        end = log.reason or ""
        if len(out) >= samples or log.reason not in ("path_end",):
            break
        path = list(reversed(path))
    coverage = band_coverage(np.asarray(xy))
    if end == "samples":
        why = "sample budget reached first"
    else:
        at = f" at ({xy[-1][0]:.1f}, {xy[-1][1]:.1f})" if xy else ""
        why = f"the drive ended: {end}{at}"
    missing = {b: why for b, c in coverage.items() if c < DRIVEN_COVERAGE}
    report = TourReport(coverage, missing, end, recoveries, skipped, min(len(out), samples))
    return out[:samples], arte, report


def collect_offline(
    env: str | World,
    samples: int = 500,
    seed: int = 0,
    config: ArteConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[list[Sample], Arte]:
    """Roam the offline condition of `env` (a name, or a World to roam as it is) and collect
    `samples` self-supervised samples (`collect_tour` without its report)."""
    data, arte, _ = collect_tour(env, samples, seed, config, progress)
    return data, arte


def tour_check(env: str, condition: str, seed: int, max_time_s: float = 900.0) -> dict[str, Any]:
    """Drive the collection's tour (`drive.roam_path`, the scripted driver on the true pose)
    once through with the LiDAR off and no ARTE: the path the collection drives, without
    collecting. {"end", "coverage", "complete", "recoveries", "skipped", "at"}."""
    from arte.sim import make_world
    from arte.sim.config import LidarConfig

    world = make_world(
        env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M, lidar=LidarConfig(enabled=False)
    )
    follower = PurePursuit(roam_path(world))
    pose, xy, end = world.pose, [], "time"
    while world.time_s < max_time_s:
        cmd = follower.command(pose, world.time_s)
        if cmd is None:
            end = "path_end"
            break
        out = world.step(cmd)
        pose = out.true_pose
        xy.append(pose.position[:2])
        if out.done:
            end = str(out.reason)
            break
    cov = band_coverage(np.asarray(xy))
    return {
        "end": end, "coverage": cov, "complete": all(v >= DRIVEN_COVERAGE for v in cov.values()),
        "recoveries": follower.recoveries, "skipped": follower.skipped,
        "at": [round(float(v), 2) for v in (xy[-1] if xy else (math.nan, math.nan))],
    }  # fmt: skip


def _tour_job(args: tuple[str, str, int]) -> dict[str, Any]:
    return {"env": args[0], "condition": args[1], "seed": args[2], **tour_check(*args)}


def tour_checks(
    envs: Sequence[str],
    seeds: Sequence[int],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """`tour_check` of every env x condition x seed, in `workers` processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(e, c, int(s)) for e in envs for c in ("offline", "online") for s in seeds]
    out: list[dict[str, Any]] = []
    if workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with sharing_cores(workers), ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            for r in pool.map(_tour_job, jobs):
                out.append(r)
                if progress is not None:
                    progress(len(out), len(jobs))
    else:
        for j in jobs:
            out.append(_tour_job(j))
            if progress is not None:
                progress(len(out), len(jobs))
    return out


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
