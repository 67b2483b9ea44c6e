"""Self-supervised sample generation (paper Sec. IV-B): pair what the LiDAR saw with what the
robot then felt.

`SampleGenerator` consumes three timestamped streams, in any order and with gaps, duplicates
and late messages: poses (odometry), IMU batches, and C_n snapshots of the map. Every
`spacing_m` of travelled distance it forms a window of `window_m` of travel centred on that
point; once the IMU covers the window it yields a `Sample`: the wheel-patch mosaic cut at the
centre pose from the map as it was before the robot got there, and C_r of the IMU in the window.
Windows it cannot pair honestly are dropped and counted by reason in `stats`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from arte.core.errors import ConfigError, InputError
from arte.core.robot import RobotGeometry
from arte.core.types import F32, ImuBatch, Pose, cells_of
from arte.supervision.cost import FeltCostConfig, felt_cost
from arte.supervision.patches import MapHistory, MapSnapshot, cut_wheel_patch

DROP_REASONS = (
    "slow",  # mean speed in the window below min_speed_mps (standing still, creeping)
    "accelerating",  # start / stop: speed changed too much across the window
    "turning",  # yaw rate above max_yaw_rate_radps (skid-steer slip dominates)
    "pose_gap",  # a hole in the odometry inside the window
    "pose_jump",  # the odometry jumped inside the window (a reset, a glitch)
    "imu_gap",  # IMU missing or too sparse in the window (after waiting imu_timeout_s)
    "no_map",  # no snapshot taken far enough before the robot reached the place
    "unknown_patch",  # the patch was mostly unobserved
    "bad_cost",  # C_r not finite
)


class View(NamedTuple):
    """The same place's mosaic as the map showed it with the robot further away.

    Attributes:
        patch: (3, N, N) float32 wheel-patch mosaic of C_n, cut from an older snapshot.
        known_fraction: share of its cells that were observed.
        range_m: how far the robot was from the place when the snapshot was taken.
    """

    patch: F32
    known_fraction: float
    range_m: float


class Sample(NamedTuple):
    """One self-supervised pair {C_n, C_r}.

    Attributes:
        patch: (3, N, N) float32 wheel-patch mosaic of C_n.
        cost: C_r felt while the wheels crossed it.
        stamp_s: time at the window centre.
        x, y, yaw_rad: the pose at the window centre (world frame).
        speed_mps: mean speed over the window.
        known_fraction: share of the patch's cells that were observed.
        views: the place seen from range before (`SupervisionConfig.view_ranges_m`, one per
            range band where the map knew enough of it): what the wheels felt is also the
            label of how the place looked from afar, which is how the costmap sees most of the
            ground the planner weighs.
    """

    patch: F32
    cost: float
    stamp_s: float
    x: float
    y: float
    yaw_rad: float
    speed_mps: float
    known_fraction: float
    views: tuple[View, ...] = ()


@dataclass(frozen=True, slots=True)
class SupervisionConfig:
    """How samples are formed and which are refused.

    Attributes:
        patch_m: side of the patch (two wheel patches); an even number N of map cells
            (`patch_cells(resolution)`: 10 at 0.05 m), N/2 per wheel patch. In the loop a copy
            of the model's patch, `ArteConfig.costmap.patch_m`, set from it.
        spacing_m: travel between consecutive samples (one wheel patch: 0.25 m).
        window_m: travel over which C_r is measured: the wheels cross a 0.5 m patch.
        min_speed_mps: windows slower than this are dropped (standing still).
        max_speed_change: windows whose speed in the second half differs from the first half by
            more than this fraction are dropped (starting and stopping, which the paper excludes).
        max_yaw_rate_radps: windows turning faster than this are dropped.
        max_pose_gap_s: longest hole in the poses inside a window.
        max_imu_gap_s: longest hole in the IMU inside a window.
        min_imu_rate_hz: fewest IMU samples per second of window.
        imu_timeout_s: how long (stream time, measured by poses) a window waits for late IMU.
        lookback_m: the patch comes from a snapshot taken with the robot at least this far away.
        min_known_fraction: patches with fewer observed cells are dropped.
        snapshot_spacing_m: robot travel between kept map snapshots.
        snapshots_kept: how many snapshots are kept.
        view_ranges_m: range bands [near, far) of the far views: for each, the sample also
            carries its place's mosaic from the newest snapshot taken with the robot that far
            from it (`Sample.views`), if the map knew at least `view_min_known_fraction` of it
            then. () : no views. Default 3-4.5, 4.5-6 and 6-8 m: nearer than 3 m a view adds
            nothing to the sample's own patch (the LiDAR's blind ring: the map changes little
            in the last 3 m of the approach), and seen ahead along the path a place beyond 6-8 m
            is mostly unobserved (median known share 0.85 at 3 m, 0.53 at 5 m, 0.28 at 7 m,
            0.07 at 9 m on env1's tour; docs/arte.md, "Far views").
        view_min_known_fraction: the least observed share of a view's mosaic; in the loop a
            copy of the costmap's `min_known_fraction` (a view is kept where the costmap would
            score the place), set from it.
        far_snapshot_spacing_m, far_snapshots_kept: the sparse ring of snapshots the far views
            are cut from (every 1 m of travel, the newest 12: 12 m back).
        history_s: how much pose / IMU history is kept behind the oldest pending window.
        max_pose_jump_m, max_speed_mps: a step between consecutive poses longer than
            `max_pose_jump_m + max_speed_mps * dt` is a pose jump (an odometry reset or a
            glitch): it adds no travel, and a window that holds it is dropped ("pose_jump").
            The defaults are `ArteConfig`'s.
        robot: the robot whose wheels place the patches; in the loop a copy of
            `ArteConfig.robot`, set from it.

    Every field is checked (ConfigError naming it): lengths and times finite and > 0 (rates,
    speeds, fractions >= 0), sizes bounded (`snapshots_kept` 1..1000: each holds a C_n map).
    """

    patch_m: float = 0.5
    spacing_m: float = 0.25
    window_m: float = 0.5
    min_speed_mps: float = 0.15
    max_speed_change: float = 0.35
    max_yaw_rate_radps: float = 0.8
    max_pose_gap_s: float = 0.3
    max_imu_gap_s: float = 0.05
    min_imu_rate_hz: float = 100.0
    imu_timeout_s: float = 1.0
    lookback_m: float = 1.0
    min_known_fraction: float = 0.6
    snapshot_spacing_m: float = 0.25
    snapshots_kept: int = 24
    view_ranges_m: tuple[tuple[float, float], ...] = ((3.0, 4.5), (4.5, 6.0), (6.0, 8.0))
    view_min_known_fraction: float = 0.5
    far_snapshot_spacing_m: float = 1.0
    far_snapshots_kept: int = 12
    history_s: float = 10.0
    max_pose_jump_m: float = 2.0
    max_speed_mps: float = 5.0
    felt: FeltCostConfig = field(default_factory=FeltCostConfig)
    robot: RobotGeometry = field(default_factory=RobotGeometry)

    def __post_init__(self) -> None:
        # (field, lowest allowed, whether the lowest is allowed, highest)
        bounds = (
            ("patch_m", 0.0, False, 10.0),
            ("spacing_m", 0.0, False, 100.0),
            ("window_m", 0.0, False, 100.0),
            ("min_speed_mps", 0.0, True, 100.0),
            ("max_speed_change", 0.0, True, 1e3),
            ("max_yaw_rate_radps", 0.0, False, 1e3),
            ("max_pose_gap_s", 0.0, False, 3600.0),
            ("max_imu_gap_s", 0.0, False, 3600.0),
            ("min_imu_rate_hz", 0.0, True, 1e6),
            ("imu_timeout_s", 0.0, False, 3600.0),
            ("lookback_m", 0.0, True, 1e3),
            ("min_known_fraction", 0.0, True, 1.0),
            ("snapshot_spacing_m", 0.0, False, 1e3),
            ("view_min_known_fraction", 0.0, True, 1.0),
            ("far_snapshot_spacing_m", 0.0, False, 1e3),
            ("history_s", 0.0, False, 3600.0),
            ("max_pose_jump_m", 0.0, False, 1e6),
            ("max_speed_mps", 0.0, False, 1e3),
        )
        for name, low, closed, high in bounds:
            v = getattr(self, name)
            ok = (
                isinstance(v, int | float)
                and not isinstance(v, bool)
                and math.isfinite(v)
                and (v >= low if closed else v > low)
                and v <= high
            )
            if not ok:
                side = ">=" if closed else ">"
                raise ConfigError(
                    f"SupervisionConfig.{name} must be a finite number {side} {low:g} and "
                    f"<= {high:g}, got {v!r}"
                )
        for name in ("snapshots_kept", "far_snapshots_kept"):
            n = getattr(self, name)
            if not (isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= 1000) or (
                name == "snapshots_kept" and n < 1
            ):
                low = 1 if name == "snapshots_kept" else 0
                raise ConfigError(
                    f"SupervisionConfig.{name} must be an int in {low}..1000, got {n!r}"
                )
        ranges = self.view_ranges_m
        ok = isinstance(ranges, tuple) and len(ranges) <= 16
        for r in ranges if ok else ():
            ok = ok and (
                isinstance(r, tuple)
                and len(r) == 2
                and all(isinstance(v, int | float) and math.isfinite(v) for v in r)
                and 0 <= r[0] < r[1] <= 1e3
            )
        if not ok:
            raise ConfigError(
                f"SupervisionConfig.view_ranges_m must be at most 16 (near, far) pairs with "
                f"0 <= near < far <= 1000 m, got {ranges!r}"
            )

    def patch_cells(self, resolution_m: float) -> int:
        """N, the patch side in cells at this map resolution (ConfigError if not even)."""
        return cells_of(self.patch_m, resolution_m, "SupervisionConfig.patch_m", even=True)


class SampleGenerator:
    """Pairs poses, IMU and map snapshots into `Sample`s (see the module docstring)."""

    def __init__(self, config: SupervisionConfig | None = None) -> None:
        self.config = config or SupervisionConfig()
        cfg = self.config
        far = cfg.far_snapshots_kept if cfg.view_ranges_m else 0
        self.history = MapHistory(
            cfg.snapshot_spacing_m, cfg.snapshots_kept, cfg.far_snapshot_spacing_m, far
        )
        self._pt = np.zeros(0)  # pose stamps, sorted, unique
        self._pxy = np.zeros((0, 2))
        self._pyaw = np.zeros(0)  # unwrapped later
        self._d0 = 0.0  # travelled distance at the first kept pose
        self._it = np.zeros(0)
        self._ia = np.zeros((0, 3), np.float32)
        self._iw = np.zeros((0, 3), np.float32)
        self._next_s: float | None = None  # distance of the next window centre
        self._consumed_t = -math.inf  # messages older than this can no longer be used
        self._jump_t = np.zeros(0)  # start stamps of the pose jumps among the kept poses
        self._hole_t = np.zeros(0)  # start stamps of holes longer than history_s
        self.stats: Counter[str] = Counter()

    # -- streams ------------------------------------------------------------------------------
    def add_pose(self, pose: Pose) -> None:
        """Add an odometry pose (any order; duplicates and too-late ones are counted, dropped)."""
        t = pose.stamp_s
        if t <= self._consumed_t:
            self.stats["late_pose"] += 1
            return
        i = int(np.searchsorted(self._pt, t))
        if i < self._pt.size and self._pt[i] == t:
            self.stats["duplicate_pose"] += 1
            return
        if i < self._pt.size:
            self.stats["reordered_pose"] += 1
        self._pt = np.insert(self._pt, i, t)
        self._pxy = np.insert(self._pxy, i, pose.position[:2], axis=0)
        self._pyaw = np.insert(self._pyaw, i, pose.yaw_rad)
        self.stats["poses"] += 1

    def add_imu(self, imu: ImuBatch) -> None:
        """Add IMU samples (any order; duplicates and too-late samples are counted, dropped)."""
        if not isinstance(imu, ImuBatch):
            raise InputError(f"add_imu needs an ImuBatch, got {type(imu).__name__}")
        if len(imu) == 0:
            return
        t = imu.stamps_s
        fresh = t > self._consumed_t
        if not fresh.all():
            self.stats["late_imu"] += int((~fresh).sum())
        t, a, w = t[fresh], imu.linear_acceleration[fresh], imu.angular_velocity[fresh]
        if t.size == 0:
            return
        ordered = self._it.size == 0 or t[0] > self._it[-1]
        allt = np.concatenate([self._it, t])
        alla = np.concatenate([self._ia, a])
        allw = np.concatenate([self._iw, w])
        if not (ordered and np.all(np.diff(t) > 0)):
            order = np.argsort(allt, kind="stable")
            allt, alla, allw = allt[order], alla[order], allw[order]
            keep = np.concatenate([[True], np.diff(allt) > 0])
            dup = int((~keep).sum())
            if dup:
                self.stats["duplicate_imu"] += dup
            if not ordered:
                self.stats["reordered_imu_batches"] += 1
            allt, alla, allw = allt[keep], alla[keep], allw[keep]
        self._it, self._ia, self._iw = allt, alla, allw
        self.stats["imu_samples"] += int(t.size)

    def add_snapshot(self, snapshot: MapSnapshot) -> bool:
        """Offer a C_n snapshot; kept if the robot moved `snapshot_spacing_m` since the last."""
        return self.history.add(snapshot)

    def wants_snapshot(self, robot_xy: tuple[float, float]) -> bool:
        """Whether `add_snapshot` would keep a snapshot taken at `robot_xy` (saves a copy)."""
        return self.history.wants(robot_xy)

    # -- samples ------------------------------------------------------------------------------
    def poll(self) -> list[Sample]:
        """Samples whose windows are complete now (may be empty)."""
        cfg = self.config
        out: list[Sample] = []
        if self._pt.size < 2:
            return out
        d = self._travel()
        half = cfg.window_m / 2
        if self._next_s is None:
            # The first window starts where the stream starts.
            self._next_s = d[0] + half
        latest_pose_t = float(self._pt[-1])
        imu_until = float(self._it[-1]) if self._it.size else -math.inf
        if self._next_s - half < d[0]:  # history forgotten: skip ahead, in one step
            k = math.ceil((d[0] - (self._next_s - half)) / cfg.spacing_m - 1e-9)
            self._next_s += k * cfg.spacing_m
        while self._next_s + half <= d[-1]:
            s = self._next_s
            t0 = float(np.interp(s - half, d, self._pt))
            t1 = float(np.interp(s + half, d, self._pt))
            if imu_until < t1 and latest_pose_t < t1 + cfg.imu_timeout_s:
                break  # wait for the IMU to catch up
            self._next_s = s + cfg.spacing_m
            sample, reason = self._make(s, t0, t1, d)
            if sample is None:
                self.stats[f"drop_{reason}"] += 1
            else:
                self.stats["samples"] += 1
                out.append(sample)
        self._trim(d)
        return out

    def _travel(self) -> np.ndarray:
        """(P,) travelled distance at each kept pose. A pose jump (a step longer than
        `max_pose_jump_m + max_speed_mps * dt`, or not finite) and a hole in the poses longer
        than `history_s` add none: the windows follow the robot's travel, not the size of a
        jump or of a long gap, so a poll costs the same whatever the jump. Their steps' start
        stamps go into `_jump_t` and `_hole_t`."""
        cfg = self.config
        steps = np.hypot(*np.diff(self._pxy, axis=0).T)
        dts = np.diff(self._pt)
        jump = ~(steps <= cfg.max_pose_jump_m + cfg.max_speed_mps * dts)  # NaN is a jump
        hole = ~jump & (dts > cfg.history_s)
        broken = jump | hole
        if broken.any():
            steps = np.where(broken, 0.0, steps)
        self._jump_t = self._pt[:-1][jump]
        self._hole_t = self._pt[:-1][hole]
        return self._d0 + np.concatenate([[0.0], np.cumsum(steps)])

    def _make(self, s: float, t0: float, t1: float, d: np.ndarray) -> tuple[Sample | None, str]:
        cfg = self.config
        dt = t1 - t0
        if dt <= 0:
            return None, "pose_gap"
        if self._jump_t.size or self._hole_t.size:  # a step [t_k, t_k+1] overlapping it
            i = int(np.searchsorted(self._pt, t0, side="right")) - 1
            j = int(np.searchsorted(self._pt, t1, side="left"))
            starts = self._pt[max(i, 0) : max(j, 0)]
            if np.isin(starts, self._jump_t).any():
                return None, "pose_jump"
            if np.isin(starts, self._hole_t).any():
                return None, "pose_gap"
        speed = cfg.window_m / dt
        if speed < cfg.min_speed_mps:
            return None, "slow"
        tc = float(np.interp(s, d, self._pt))
        inside = (self._pt >= t0) & (self._pt <= t1)
        pts = np.concatenate([[t0], self._pt[inside], [t1]])
        if np.max(np.diff(pts)) > cfg.max_pose_gap_s:
            return None, "pose_gap"
        first = (tc - t0) or 1e-9
        second = (t1 - tc) or 1e-9
        v1, v2 = (cfg.window_m / 2) / first, (cfg.window_m / 2) / second
        if abs(v2 - v1) > cfg.max_speed_change * max(v1, v2):
            return None, "accelerating"
        yaw = np.unwrap(self._pyaw)
        y0, y1, yc = (float(np.interp(t, self._pt, yaw)) for t in (t0, t1, tc))
        if abs(y1 - y0) / dt > cfg.max_yaw_rate_radps:
            return None, "turning"
        sel = (self._it >= t0) & (self._it <= t1)
        n_imu = int(sel.sum())
        if n_imu < max(cfg.felt.min_samples, cfg.min_imu_rate_hz * dt):
            return None, "imu_gap"
        its = np.concatenate([[t0], self._it[sel], [t1]])
        if np.max(np.diff(its)) > cfg.max_imu_gap_s:
            return None, "imu_gap"
        cx = float(np.interp(tc, self._pt, self._pxy[:, 0]))
        cy = float(np.interp(tc, self._pt, self._pxy[:, 1]))
        snap = self.history.lookup((cx, cy), cfg.lookback_m, stamp_s=t0)
        if snap is None:
            return None, "no_map"
        pose = Pose.from_xyz_rpy(cx, cy, 0.0, yaw_rad=yc, stamp_s=tc)
        wheels = cfg.robot.wheel_positions(pose)
        n = cfg.patch_cells(snap.spec.resolution_m)
        patch, known = cut_wheel_patch(snap.cn, snap.known, snap.spec, wheels, n)
        if known < cfg.min_known_fraction:
            return None, "unknown_patch"
        window = ImuBatch(self._it[sel].copy(), self._ia[sel].copy(), self._iw[sel].copy())
        cost = felt_cost(window, cfg.felt)
        if not math.isfinite(cost):
            return None, "bad_cost"
        views = self._views((cx, cy), wheels, n, t0)
        return Sample(patch, cost, tc, cx, cy, yc, speed, known, views), ""

    def _views(
        self, center: tuple[float, float], wheels: np.ndarray, n: int, t0: float
    ) -> tuple[View, ...]:
        """The place's mosaic from the newest snapshot in each of `view_ranges_m` taken
        before the window started, where the map knew enough of it (counted in `stats`)."""
        cfg = self.config
        out = []
        for near, far in cfg.view_ranges_m:
            snap = self.history.lookup_range(center, near, far, stamp_s=t0)
            if snap is None:
                self.stats["view_none"] += 1
                continue
            patch, known = cut_wheel_patch(snap.cn, snap.known, snap.spec, wheels, n)
            if known < cfg.view_min_known_fraction:
                self.stats["view_unknown"] += 1
                continue
            d = math.hypot(snap.robot_xy[0] - center[0], snap.robot_xy[1] - center[1])
            out.append(View(patch, known, d))
            self.stats["views"] += 1
        return tuple(out)

    def _trim(self, d: np.ndarray) -> None:
        """Forget poses and IMU older than the next window's start minus `history_s`."""
        if self._next_s is None:
            return
        start_s = self._next_s - self.config.window_m / 2
        t_start = (
            float(np.interp(start_s, d, self._pt)) if start_s <= d[-1] else float(self._pt[-1])
        )
        horizon = t_start - self.config.history_s
        k = int(np.searchsorted(self._pt, horizon))
        k = min(k, self._pt.size - 2)
        if k > 0:
            self._d0 = float(d[k])
            self._pt, self._pxy, self._pyaw = self._pt[k:], self._pxy[k:], self._pyaw[k:]
            self._consumed_t = max(self._consumed_t, horizon)
        j = int(np.searchsorted(self._it, horizon))
        if j > 0:
            self._it, self._ia, self._iw = self._it[j:], self._ia[j:], self._iw[j:]
