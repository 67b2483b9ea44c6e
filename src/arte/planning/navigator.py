"""The closed loop's decisions, with no simulator inside: RRTx plans, MPPI tracks, and the robot
recovers when it has no way on.

`Navigator` owns the global costmap, the planner and the tracker. The caller (a simulator run,
`arte.runners.episode`, or a test's kinematic robot) fuses each new local costmap with
`fuse` and asks `step(now_s, (x, y, yaw))` for the command every control period, all in the
costmap's frame (odometry).

- **One objective.** Every new global costmap becomes one `CostField` (the inflation, the unknown
  rule and the mission boundary: `arte.planning.field`), computed once; RRTx plans on it and MPPI
  tracks on the same field, so the tracker keeps exactly the planner's clearance.
- **Periods.** Every `replan_period_s` RRTx takes the latest costmap (the rewiring cascade) and
  grows by `samples_per_replan`; every `track_period_s` the robot's position enters the tree and
  MPPI computes the command along the path.
- **Recovery** (Nav2's recovery behaviours, bounded): when the robot's own cell is invalid
  (lethal, or inscribed next to a lethal cell), the cells under its body are cleared in the
  global costmap (standing on a cell is evidence it is traversable: `clear_footprint`), and the
  planner takes the cleared map at once. When RRTx has had no path for `no_path_s`, the grid
  reference (`grid_path`, Dijkstra: complete on the grid, where a sampling planner needs many
  samples to thread a narrow gap between inflated obstacles) plans from the robot, at most every
  `grid_hold_s`, and MPPI tracks its path while RRTx keeps growing. When the grid finds none
  either (no path exists), it backs up `backup_m` (if no lethal cell lies in the strip behind
  it) or else spins in place `spin_rad`, alternating, at most `max_actions` times and
  `max_time_s` in all per run. When the robot stalls (commanded for `stall_s` while it moved
  less than `stall_m` and turned less than `stall_turn_rad`: Nav2's progress checker; the
  wheels in mud, a root, a stone the LiDAR did not see), the strip `stall_block_m` deep before
  its front (behind its back when it was backing) is blocked in the global costmap
  (`block_ahead`: lethal whatever later local costmaps say, until the body stands there), and
  it backs up (or spins if the strip behind is not free), within the same budget. Every action
  is counted (`recovery`).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.limits import MAX_DURATION_S, check_int, check_number
from arte.core.robot import RobotGeometry
from arte.core.stats import RunningStats
from arte.planning.field import CostField, PlannerConfig
from arte.planning.global_map import GlobalCostmap
from arte.planning.grid import grid_path
from arte.planning.mppi import MPPIConfig, MPPITracker
from arte.planning.rrtx import RRTx


@dataclass(frozen=True, slots=True)
class RecoveryConfig:
    """What the robot does when it has no way on (Nav2's BackUp and Spin behaviours).

    Attributes:
        no_path_s: with no path for this long, a motion (backup or spin) starts. 1.0 s: two
            replans, time for the rewiring cascade to find a path after a change.
        backup_m: distance of one backup. 0.3 m: Nav2's default backup distance.
        backup_speed_mps: its speed (backwards). 0.2 m/s: 1.5 s for the default distance.
        spin_rad: angle of one spin in place. pi / 2: Nav2's default spin.
        spin_rate_radps: its yaw rate. 0.8 rad/s: about 2 s a spin.
        max_actions: motions (backups and spins) at most per run; then the robot stands.
        max_time_s: time in motions at most per run.
        grid_fallback: with RRTx pathless for `no_path_s`, plan on the grid (Dijkstra) and track
            that path. True: on a 600 x 600 map a solve takes 0.4-1.3 s, worth it only then.
        grid_hold_s: a grid path is kept this long before the grid plans again (the costmap
            changes under it). 2.0 s: about 2 m of driving.
        stall_s: commanded this long (|v| >= 0.05 m/s or |omega| >= 0.1 rad/s) while the
            robot moved less than `stall_m` and turned less than `stall_turn_rad`: stalled.
            2.0 s: at the tracker's 0.4 m/s it would have gone 0.8 m, and the simulator ends
            a run as "stuck" after 4 s (`SimConfig.stuck_time_s`). 0: never.
        stall_m, stall_turn_rad: the progress that counts (0.1 m, 0.2 rad).
        stall_block_m: depth of the strip blocked before the front on a stall (0.5 m).
    """

    no_path_s: float = 1.0
    backup_m: float = 0.3
    backup_speed_mps: float = 0.2
    spin_rad: float = math.pi / 2
    spin_rate_radps: float = 0.8
    max_actions: int = 10
    max_time_s: float = 30.0
    grid_fallback: bool = True
    grid_hold_s: float = 2.0
    stall_s: float = 2.0
    stall_m: float = 0.1
    stall_turn_rad: float = 0.2
    stall_block_m: float = 0.5

    def __post_init__(self) -> None:
        for name in ("no_path_s", "backup_m", "spin_rad", "max_time_s", "grid_hold_s",
                     "stall_s", "stall_m", "stall_turn_rad"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 86400):
                raise ConfigError(f"RecoveryConfig.{name} must lie in [0, 86400], got {v!r}")
        for name in ("backup_speed_mps", "spin_rate_radps", "stall_block_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= 100):
                raise ConfigError(f"RecoveryConfig.{name} must lie in (0, 100], got {v!r}")
        if not (isinstance(self.max_actions, int) and 0 <= self.max_actions <= 10**6):
            raise ConfigError(
                f"RecoveryConfig.max_actions must be an int in [0, 10**6], got {self.max_actions!r}"
            )


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """The navigator's settings (the closed loop's, `NavigateConfig`, feeds it).

    Attributes:
        initial_samples: RRTx's samples for its first solve (a count, not a time: the same
            run on a loaded and an idle machine).
        samples_per_replan: samples added at each replan.
        replan_period_s: how often RRTx takes the latest costmap.
        track_period_s: MPPI's command period.
        planner, tracker, recovery: the components' configs.
    """

    initial_samples: int = 4000
    samples_per_replan: int = 100
    replan_period_s: float = 0.5
    track_period_s: float = 0.1
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    tracker: MPPIConfig = field(default_factory=MPPIConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)

    def __post_init__(self) -> None:
        # Limits (docs/settings.md): periods in (0, 1 day]; planner samples at most 10**7 at
        # first and 10**6 a replan (RRTx keeps every node)
        owner = "LoopConfig"
        for name in ("replan_period_s", "track_period_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{owner}.{name} must be a finite number > 0, got {v!r}")
            check_number(owner, name, v, lo=0, lo_open=True, hi=MAX_DURATION_S)
        check_int(owner, "initial_samples", self.initial_samples, 1, 10**7)
        check_int(owner, "samples_per_replan", self.samples_per_replan, 0, 10**6)

    def bounded(self, boundary_xy: tuple[tuple[float, float], ...] | None) -> LoopConfig:
        """These settings with the planner kept inside `boundary_xy` (the costmap's frame)."""
        return replace(self, planner=replace(self.planner, boundary_xy=boundary_xy))


@dataclass(frozen=True, slots=True)
class NavigatorCounts:
    """What a navigator counted over a run (all zero before it ran).

    Attributes:
        replans: replans done.
        no_path: track decisions without an RRTx path.
        robot_on_invalid: track decisions with the robot on an invalid cell even after
            clearing its footprint.
        recovery: the recovery's counts (`Navigator.recovery`'s keys).
    """

    replans: int = 0
    no_path: int = 0
    robot_on_invalid: int = 0
    recovery: dict[str, Any] = field(default_factory=dict)


class Navigator:
    """Plans, tracks and recovers on a global costmap (the module docstring).

    Args:
        gmap: the global costmap (the navigator fuses into it and clears footprints in it).
        goal_xy: the goal in the costmap's frame.
        robot: the robot's geometry (footprint, limits).
        config: the settings.
        seed: the planner's and the tracker's seed.

    Attributes:
        replans, no_path, robot_on_invalid: counts (replans done; track decisions without an
            RRTx path; track decisions with the robot on an invalid cell even after clearing
            its footprint).
        recovery: counts of the recovery's actions (footprint_clears, cells_cleared; grid_plans:
            grid solves, grid_cycles: track decisions on a grid path; backups, spins, time_s:
            in motions; exhausted: the motion budget was spent while still needed).
        stats: RunningStats of the "replan" and "track" stages (ms).
        replanned: whether the last `step` replanned.
    """

    def __init__(
        self,
        gmap: GlobalCostmap,
        goal_xy: tuple[float, float],
        robot: RobotGeometry,
        config: LoopConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.config = cfg = config or LoopConfig()
        self.gmap = gmap
        self.robot = robot
        self._costmap = gmap.costmap()
        self.planner = RRTx(self._costmap, goal_xy, cfg.planner, seed=seed)
        self.tracker = MPPITracker(cfg.tracker, robot, seed=seed)
        self.replans = 0
        self.no_path = 0
        self.robot_on_invalid = 0
        self.recovery: dict[str, Any] = {
            "footprint_clears": 0,
            "cells_cleared": 0,
            "grid_plans": 0,
            "grid_cycles": 0,
            "backups": 0,
            "spins": 0,
            "time_s": 0.0,
            "exhausted": False,
            "stalls": 0,
            "cells_blocked": 0,
        }
        self.stats = {"replan": RunningStats(), "track": RunningStats()}
        self.replanned = False
        self._started = False
        self._cmd = (0.0, 0.0)
        self._last_replan = self._last_track = -math.inf
        self._no_path_since: float | None = None
        self._action: tuple[float, float, float] | None = None  # (end_s, v, omega)
        self._action_start = 0.0
        self._spin_sign = 1.0
        self._goal = self.planner.goal_xy
        self._grid: np.ndarray | None = None  # the grid fallback's path and when it was made
        self._grid_s = -math.inf
        self._progress: tuple[float, float, float, float] | None = None  # (t, x, y, yaw)

    # -- inputs ---------------------------------------------------------------------------

    def fuse(self, local: Costmap) -> int:
        """Fuse a local costmap into the global one; the planner and the tracker take it at
        their next period. Returns the cells changed."""
        n = self.gmap.fuse(local)
        if n:
            self._costmap = self.gmap.costmap()
        return n

    @property
    def costmap(self) -> Costmap:
        """The global costmap as of the latest fuse or clear."""
        return self._costmap

    @property
    def field(self) -> CostField:
        """The objective of the latest costmap (computed once per costmap)."""
        return CostField.from_costmap(self._costmap, self.config.planner)

    def path(self) -> np.ndarray:
        """The planner's path now ((0, 2) if none)."""
        return self.planner.path()

    def counts(self) -> NavigatorCounts:
        """A copy of the counters so far (the run's summary takes them at the end)."""
        return NavigatorCounts(
            self.replans, self.no_path, self.robot_on_invalid, dict(self.recovery)
        )

    # -- the loop -------------------------------------------------------------------------

    def step(self, now_s: float, pose: tuple[float, float, float]) -> tuple[float, float]:
        """The command (v, omega) for the next control period at time `now_s`, the robot at
        `pose` = (x, y, yaw) in the costmap's frame."""
        cfg = self.config
        x, y, yaw = (float(v) for v in pose)
        self.replanned = False
        if not self._started:
            self._start(now_s, x, y, yaw)
        if now_s - self._last_replan >= cfg.replan_period_s - 1e-9:
            t0 = time.perf_counter()
            self.planner.update_costmap(self._costmap)
            self._grow(x, y, cfg.samples_per_replan)
            self.stats["replan"].add((time.perf_counter() - t0) * 1e3)
            self.replans += 1
            self._last_replan = now_s
            self.replanned = True
        if self._action is not None:
            end, v, w = self._action
            if now_s < end - 1e-9:
                return (v, w)
            self.recovery["time_s"] += now_s - self._action_start
            self._action = None
            self._no_path_since = None
            self._progress = None
            self.tracker.reset()
            self._cmd = (0.0, 0.0)
        if self._stalled(now_s, x, y, yaw):
            return self._unstall(now_s, x, y, yaw)
        if now_s - self._last_track >= cfg.track_period_s - 1e-9 or self._cmd == (0.0, 0.0):
            t0 = time.perf_counter()
            self._cmd = self._track(now_s, x, y, yaw)
            self.stats["track"].add((time.perf_counter() - t0) * 1e3)
            self._last_track = now_s
        return self._cmd

    def _start(self, now_s: float, x: float, y: float, yaw: float) -> None:
        self._started = True
        if not self.field.valid_at((x, y))[0]:
            self._clear(x, y, yaw)
        self._grow(x, y, self.config.initial_samples)
        self._last_replan = now_s

    def _grow(self, x: float, y: float, samples: int) -> None:
        """Grow the planner from the robot (the initial solve's samples if it has not had
        them, warm-started from a coarse grid: a start on an invalid cell postpones it)."""
        first = not self.planner.samples
        if first:
            samples = max(samples, self.config.initial_samples)
        if samples:
            # the robot on an invalid cell: grow the next time
            with contextlib.suppress(InputError):
                self.planner.plan((x, y), max_samples=samples, warm_start=first)

    def _clear(self, x: float, y: float, yaw: float) -> bool:
        """Clear the body's cells in the global costmap; the planner takes the map at once."""
        n = self.gmap.clear_footprint((x, y), yaw, self.robot.length_m, self.robot.width_m)
        if not n:
            return False
        self.recovery["footprint_clears"] += 1
        self.recovery["cells_cleared"] += n
        self._costmap = self.gmap.costmap()
        self.planner.update_costmap(self._costmap)
        return True

    def _track(self, now_s: float, x: float, y: float, yaw: float) -> tuple[float, float]:
        try:
            self.planner.set_robot((x, y))
            on_invalid = False
        except InputError:
            on_invalid = True
        if on_invalid and self._clear(x, y, yaw):
            if not self.planner.samples:
                self._grow(x, y, 0)
            with contextlib.suppress(InputError):
                self.planner.set_robot((x, y))
                on_invalid = False
        if on_invalid:
            self.robot_on_invalid += 1
        path = self.planner.path()
        if len(path) >= 2:
            self._no_path_since = None
            self._grid = None
            return self.tracker.command((x, y, yaw), path, self.field)
        self.no_path += 1
        if self._no_path_since is None:
            self._no_path_since = now_s
        if now_s - self._no_path_since >= self.config.recovery.no_path_s - 1e-9:
            grid = self._grid_path(now_s, x, y)
            if grid is not None:
                self.recovery["grid_cycles"] += 1
                return self.tracker.command((x, y, yaw), grid, self.field)
            return self._recover(now_s, x, y, yaw)
        return (0.0, 0.0)

    def _grid_path(self, now_s: float, x: float, y: float) -> np.ndarray | None:
        """The grid reference's path from the robot (kept `grid_hold_s`), or None if there is
        none (or the fallback is off, or the robot's cell is invalid)."""
        rc = self.config.recovery
        if not rc.grid_fallback:
            return None
        if now_s - self._grid_s < rc.grid_hold_s - 1e-9:
            return self._grid
        self._grid_s = now_s
        self.recovery["grid_plans"] += 1
        try:
            found = grid_path(self.field, (x, y), self._goal)
        except InputError:
            self._grid = None
            return None
        self._grid = np.vstack([[x, y], found.path]) if len(found.path) else None
        return self._grid

    def _recover(self, now_s: float, x: float, y: float, yaw: float) -> tuple[float, float]:
        """Start a backup or a spin (alternating, a backup only with the strip behind free of
        lethal cells), within the run's budget; (0, 0) when it is spent."""
        rc, rec = self.config.recovery, self.recovery
        done = rec["backups"] + rec["spins"]
        if done >= rc.max_actions or rec["time_s"] >= rc.max_time_s:
            rec["exhausted"] = True
            return (0.0, 0.0)
        if done % 2 == 0 and rc.backup_m > 0 and self._clear_behind(x, y, yaw):
            rec["backups"] += 1
            v, w, dur = -rc.backup_speed_mps, 0.0, rc.backup_m / rc.backup_speed_mps
        else:
            rec["spins"] += 1
            v, w, dur = 0.0, self._spin_sign * rc.spin_rate_radps, rc.spin_rad / rc.spin_rate_radps
            self._spin_sign = -self._spin_sign
        self._action = (now_s + dur, v, w)
        self._action_start = now_s
        return (v, w)

    def _stalled(self, now_s: float, x: float, y: float, yaw: float) -> bool:
        """Whether the robot has been commanded for `stall_s` without progress (the
        progress reference restarts when it is not commanded or it moved or turned enough)."""
        rc = self.config.recovery
        v, w = self._cmd
        ref = self._progress
        if ref is not None and (abs(v) >= 0.05 or abs(w) >= 0.1):
            turned = abs(math.remainder(yaw - ref[3], math.tau))
            if math.hypot(x - ref[1], y - ref[2]) < rc.stall_m and turned < rc.stall_turn_rad:
                return rc.stall_s > 0 and now_s - ref[0] >= rc.stall_s - 1e-9
        self._progress = (now_s, x, y, yaw)
        return False

    def _unstall(self, now_s: float, x: float, y: float, yaw: float) -> tuple[float, float]:
        """Block the strip the robot could not drive into and back away from it (the
        recovery's budget permitting)."""
        rc, rec = self.config.recovery, self.recovery
        v = self._cmd[0]
        self._progress = None
        rec["stalls"] += 1
        if abs(v) >= 0.05:
            reach = rc.stall_block_m if v > 0 else -rc.stall_block_m
            n = self.gmap.block_ahead((x, y), yaw, self.robot.length_m, self.robot.width_m,
                                      reach)  # fmt: skip
            if n:
                rec["cells_blocked"] += n
                self._costmap = self.gmap.costmap()
                self.planner.update_costmap(self._costmap)
        self.tracker.reset()
        done = rec["backups"] + rec["spins"]
        if done >= rc.max_actions or rec["time_s"] >= rc.max_time_s:
            rec["exhausted"] = True
            self._cmd = (0.0, 0.0)
            return self._cmd
        if v > 0 and rc.backup_m > 0 and self._clear_behind(x, y, yaw):
            rec["backups"] += 1
            cmd, dur = (-rc.backup_speed_mps, 0.0), rc.backup_m / rc.backup_speed_mps
        else:
            rec["spins"] += 1
            cmd = (0.0, self._spin_sign * rc.spin_rate_radps)
            dur = rc.spin_rad / rc.spin_rate_radps
            self._spin_sign = -self._spin_sign
        self._action = (now_s + dur, *cmd)
        self._action_start = now_s
        self._cmd = cmd
        return cmd

    def _clear_behind(self, x: float, y: float, yaw: float) -> bool:
        """Whether no lethal cell lies in the strip the body sweeps backing up `backup_m`."""
        cm = self._costmap
        spec = cm.spec
        r = self.robot
        back = self.config.recovery.backup_m + 0.5 * r.length_m
        s = np.arange(0.0, back + 1e-9, 0.5 * spec.resolution_m)
        t = np.arange(-0.5 * r.width_m, 0.5 * r.width_m + 1e-9, 0.5 * spec.resolution_m)
        ss, tt = np.meshgrid(s, t)
        ca, sa = math.cos(yaw), math.sin(yaw)
        pts = np.stack([x - ss * ca - tt * sa, y - ss * sa + tt * ca], -1).reshape(-1, 2)
        rc = spec.world_to_index(pts)
        if not spec.contains(rc).all():
            return False
        return not bool(cm.lethal[rc[:, 0], rc[:, 1]].any())
