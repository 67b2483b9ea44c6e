"""Closed-loop navigation: the simulator, ARTE, the global costmap, RRTx and MPPI, start to goal.

One run (`navigate`) is what the paper's Table II measures once:

1. The robot stands still for `settle_s` while the LiDAR scans, so that ARTE has a first
   costmap (a robot waits for its map before it moves).
2. The mission's goal is put into the odometry frame once (the frame starts at the start pose,
   which the operator knows); from then on everything the robot does is in that frame and from
   what a robot has: odometry, IMU, scans. The simulator's truth only scores.
3. Every control period (20 Hz) ARTE takes the period's odometry, IMU and scan, learns, and
   refreshes its local costmap; each new local costmap is fused into the global costmap.
4. The decisions are `arte.planning.navigator.Navigator`'s (no simulator inside), reached
   through `arte.runners.drive.Drive` (the costmap joined to the planner, as the ROS node
   plans): every
   `replan_period_s` RRTx takes the global costmap (re-costing what changed and rewiring) and
   grows its graph by `samples_per_replan` samples; every `track_period_s` (10 Hz) the
   robot's odometry position enters the tree and MPPI computes the command along the path on
   the same objective (one `CostField` per costmap: the inflation, the unknown rule, the
   mission boundary). With no way on it recovers (clears its footprint, backs up, spins),
   bounded and counted in the summary's `recovery`.
5. The mission boundary (`NavigateConfig.boundary_xy`, world frame; by default the world's
   extent less `boundary_margin_m`) is put into the odometry frame with the start pose, as
   the goal is, and bounds the planner.
6. The run ends at the goal (the world's goal radius), or when the robot is stuck, flipped or
   out of time; every ending is recorded and said.

With a `RerunLog` (`rerun=`, `arte navigate --rerun FILE.rrd`) each cycle also logs the scan
as ARTE placed it in the odometry frame, the odometry pose (and so the trajectory), the
learner's loss and the command; whenever the local costmap was refreshed, but at most once per
`RERUN_COSTMAP_PERIOD_S` of simulated time, its cost and uncertainty layers; and the planner's
path at every replan. Without one the loop is the same as before (one `is None` test a cycle).

A study sees the drive through observers (`observers`, `arte.runners.observer.Observer`:
told at the start, after each control period with the step, what `Arte.process` did and the
loop, and at the end; Table II's map of everything seen) and may give the costmap fused in
place of ARTE's (`local_costmap`: the Oracle's true cost), without wrapping the loop.

`arte.runners.episode_files.write_navigation` writes `summary.json` (success, reason, time, path
length, PMI table,
samples learned, replans, recovery counts, the boundary, per-stage timings), the IMU log (`imu.npz`), the trajectories
(`trajectory.npz`: truth in the world frame, odometry) and `trajectory.png` (the trajectory on
the final global costmap, beside the reference routes).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.stats import RunningStats
from arte.core.types import ImuBatch, Pose
from arte.core.world import StepOutput, World
from arte.metrics.pmi import PMIConfig, pmi_scores
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.methods import method as method_of
from arte.pipeline.offline import load_offline
from arte.planning.global_map import GlobalMapConfig
from arte.planning.navigator import LoopConfig
from arte.runners.drive import Drive, LocalCostmap
from arte.runners.observer import Observer
from arte.runners.prior_map import PRIOR_PERIOD_S, PriorMap, PriorPricing
from arte.runners.samples import cached_offline_model
from arte.runners.tour import robot_geometry

if TYPE_CHECKING:
    from arte.io.rerun_log import RerunLog
    from arte.mapping.gridmap import GridMap

STAGES = ("arte", "fuse", "prior", "replan", "track", "cycle")
RERUN_COSTMAP_PERIOD_S = 1.0
"""Least simulated time between two costmaps in a Rerun log (a 20 Hz costmap would make a
few-minute run a gigabyte file)."""

EpisodeObserver = Observer[StepOutput]
"""An observer of the episode (`navigate`'s `observers`): its cycles are the simulator's steps,
one a control period."""


@dataclass(frozen=True, slots=True)
class NavigateConfig:
    """One closed-loop run's settings (the components' defaults are theirs).

    Attributes:
        max_time_s: the run ends as "timeout" after this much simulated time (a 36 m route at
            the tracker's 0.4-1 m/s takes 40-90 s).
        settle_s: standing still at the start while the first scans come in.
        navigator: the navigator's settings, their one home (`LoopConfig`: RRTx's first solve
            of 4000 samples, a count so that a run does not depend on the machine's load, and
            100 a replan every 0.5 s; MPPI at 10 Hz, the paper's tracker rate; the planner,
            tracker and recovery configs). `navigate` bounds its planner by the mission
            boundary.
        boundary_xy: the mission boundary, a polygon of (x, y) vertices in the WORLD frame
            (the frame the operator gives the goal in; `navigate` puts it into the odometry
            frame with the start pose, as it does the goal). None: the world's extent
            (`World.terrain.half_extent_m`) less `boundary_margin_m`, the simulator's case;
            on a robot, give the polygon. The planner never plans outside it.
        boundary_margin_m: how far inside the world's edge the default boundary runs. 1.5 m:
            the simulator ends a run as "left_world" 1 m from the edge
            (`SimConfig.world_margin_m`), and half the body is 0.5 m.
        global_map, pmi: the components' configs.
        prior_period_s: with a prior map (`navigate(prior=...)`), the least time between two
            pricings of it while the model learns (`runners.prior_map.PRIOR_PERIOD_S`).
    """

    max_time_s: float = 180.0
    settle_s: float = 1.0
    navigator: LoopConfig = field(default_factory=LoopConfig)
    global_map: GlobalMapConfig = field(default_factory=GlobalMapConfig)
    pmi: PMIConfig = field(default_factory=PMIConfig)
    boundary_xy: tuple[tuple[float, float], ...] | None = None
    boundary_margin_m: float = 1.5
    prior_period_s: float = PRIOR_PERIOD_S

    def __post_init__(self) -> None:
        v = self.max_time_s
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"NavigateConfig.max_time_s must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ConfigError(f"NavigateConfig.settle_s must be >= 0, got {self.settle_s!r}")
        # Limits (docs/settings.md): times at most a day (the navigator checks its own)
        from arte.core.limits import MAX_DURATION_S, check_number

        owner = "NavigateConfig"
        for name in ("max_time_s", "settle_s", "prior_period_s"):
            check_number(owner, name, getattr(self, name), lo=0, hi=MAX_DURATION_S)
        check_number(owner, "boundary_margin_m", self.boundary_margin_m, lo=0, hi=1e4)
        if self.boundary_xy is not None:  # the planner's checks, on the world-frame polygon
            try:
                checked = replace(self.navigator.planner, boundary_xy=self.boundary_xy)
            except ConfigError as e:
                raise ConfigError(
                    f"NavigateConfig.boundary_xy (world frame): {e}".replace("PlannerConfig.", "")
                ) from e
            object.__setattr__(self, "boundary_xy", checked.boundary_xy)  # any (x, y) sequence


def mission_boundary(world: World, config: NavigateConfig) -> np.ndarray:
    """(M, 2) world-frame polygon of the mission boundary: `config.boundary_xy`, or the world's
    extent less `config.boundary_margin_m`."""
    if config.boundary_xy is not None:
        return np.asarray(config.boundary_xy, np.float64)
    hx, hy = world.terrain.half_extent_m
    m = config.boundary_margin_m
    if not (hx > m and hy > m):
        raise ConfigError(
            f"NavigateConfig.boundary_margin_m {m} leaves nothing of the world's extent "
            f"±{hx} × ±{hy} m"
        )
    return np.array([[-hx + m, -hy + m], [hx - m, -hy + m], [hx - m, hy - m], [-hx + m, hy - m]])


def check_inside_boundary(name: str, xy: tuple[float, float], polygon: np.ndarray) -> None:
    """InputError, in the world frame, if `xy` lies outside the mission boundary `polygon`.

    The start and the goal are checked before the first cycle: a start outside would back up
    and spin until the time limit, a goal outside be refused by the planner as an invalid cell
    in odometry-frame coordinates."""
    from arte.planning.field import inside_polygon

    x, y = xy
    if not inside_polygon(np.array([x]), np.array([y]), np.asarray(polygon, np.float64))[0]:
        (x0, y0), (x1, y1) = polygon.min(axis=0), polygon.max(axis=0)
        raise InputError(
            f"the {name} ({x:.3f}, {y:.3f}) is outside the mission boundary (world frame; "
            f"its {len(polygon)} vertices span [{x0:.3f}, {x1:.3f}] × [{y0:.3f}, {y1:.3f}]): "
            f"move the {name} or widen boundary_xy / boundary_margin_m"
        )


@dataclass(slots=True)
class NavigationResult:
    """What one run did. Frames: `true_xy` world (truth), `odom_xy` odometry."""

    success: bool
    reason: str
    message: str
    time_s: float
    path_length_m: float
    goal_distance_m: float
    samples: int
    learning_steps: int
    replans: int
    no_path_cycles: int
    robot_on_invalid: int
    recovery: dict[str, Any]
    boundary_xy: list[tuple[float, float]]
    pmi: dict[str, dict[str, float]]
    timings_ms: dict[str, dict[str, float]]
    true_xy: np.ndarray
    odom_xy: np.ndarray
    imu: ImuBatch
    costmap: Costmap
    odom_to_world: Pose
    routes: dict[str, list[tuple[float, float]]]
    goal_xy: tuple[float, float]
    start_xy: tuple[float, float]
    settings: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The JSON-able summary (no arrays)."""
        return {
            "success": self.success,
            "reason": self.reason,
            "message": self.message,
            "time_s": round(self.time_s, 3),
            "path_length_m": round(self.path_length_m, 3),
            "goal_distance_m": round(self.goal_distance_m, 3),
            "samples_learned": self.samples,
            "learning_steps": self.learning_steps,
            "replans": self.replans,
            "no_path_cycles": self.no_path_cycles,
            "robot_on_invalid_cell": self.robot_on_invalid,
            "recovery": self.recovery,
            "boundary_xy_world": [[round(x, 3), round(y, 3)] for x, y in self.boundary_xy],
            "pmi": self.pmi,
            "timings_ms": self.timings_ms,
            "settings": self.settings,
        }


_MESSAGES = {
    "goal": "reached the goal",
    "stuck": "stuck: the robot did not move while commanded",
    "flipped": "flipped over",
    "left_world": "left the world",
    "unstable": "the physics became unstable",
    "timeout": "out of time before the goal",
}


def _odom_xy_yaw(pose: Pose) -> tuple[float, float, float]:
    return float(pose.position[0]), float(pose.position[1]), pose.yaw_rad


def navigate(
    world: World,
    arte: Arte,
    config: NavigateConfig | None = None,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
    rerun: RerunLog | None = None,
    observers: Sequence[EpisodeObserver] = (),
    local_costmap: LocalCostmap | None = None,
    prior: PriorMap | None = None,
    prior_seen: GridMap | None = None,
) -> NavigationResult:
    """Drive `world`'s robot from its start to its goal with `arte` making the costmap, RRTx
    planning and MPPI tracking (see the module docstring); `rerun` logs the run (the caller
    opens and closes it). Every observer is told the start, each control period and the end,
    in order; `local_costmap` (default: none) gives the costmap fused into the planner's map
    in place of each new local costmap of `arte` (the Rerun log keeps `arte`'s own). `prior`
    (default: none), the map kept from an earlier tour from the same start, is priced by
    `arte`'s model and fused into the global map at the first cycle, and again after learning
    steps at most once every `prior_period_s` (`runners.prior_map`; through `local_costmap`
    when that is given). `prior_seen` (default: none), a map of the prior's grid that the
    caller keeps of everything the drive saw (an observer inserting each scan), is laid over the
    prior at each pricing after the first (`PriorPricing`)."""
    cfg = config or NavigateConfig()
    robot = world.robot.geometry()
    extrinsic = world.lidar_extrinsic
    origin = world.odom_origin  # the start pose: the mission's goal in the robot's frame
    gx, gy = world.goal
    goal_odom = origin.inverse().transform_points(np.array([[gx, gy, 0.0]]))[0, :2]
    goal = (float(goal_odom[0]), float(goal_odom[1]))
    stats = {k: RunningStats() for k in STAGES}
    imu_t: list[np.ndarray] = []
    imu_a: list[np.ndarray] = []
    imu_w: list[np.ndarray] = []
    true_xy: list[tuple[float, float]] = [tuple(world.pose.position[:2])]  # type: ignore[list-item]
    odom_xy: list[tuple[float, float]] = []
    bound_world = mission_boundary(world, cfg)
    start_xy = (float(world.pose.position[0]), float(world.pose.position[1]))
    check_inside_boundary("start", start_xy, bound_world)
    check_inside_boundary("goal", (float(gx), float(gy)), bound_world)
    bound_odom = origin.inverse().transform_points(
        np.column_stack([bound_world, np.zeros(len(bound_world))])
    )[:, :2]
    loop = cfg.navigator.bounded(tuple((float(px), float(py)) for px, py in bound_odom))
    # the navigator starts once the first costmap came; until then the global map fuses
    drive = Drive(goal, robot, loop, cfg.global_map, seed=seed, local_costmap=local_costmap)
    stats["fuse"] = drive.stats["fuse"]
    pricing = None if prior is None else PriorPricing(prior, cfg.prior_period_s, prior_seen)
    odom = Pose.from_xyz_rpy(0.0, 0.0, 0.0)
    reason: str | None = None
    t_sim = 0.0
    logged: dict[str, Any] = {"scan": None, "costmap_s": -math.inf}  # what `rerun` last got

    def log_cycle(rerun: RerunLog, out: Any, res: Any, cmd: tuple[float, float]) -> None:
        scan = arte.last_scan_map
        if scan is not None and scan is not logged["scan"]:  # a cycle that took a scan
            rerun.points(scan)
            logged["scan"] = scan
        rerun.pose(out.odom)
        t = out.time_s
        if (
            res.costmap_updated
            and arte.costmap is not None
            and t - logged["costmap_s"] >= RERUN_COSTMAP_PERIOD_S - 1e-9
        ):
            rerun.costmap(arte.costmap, t, z_m=out.odom.position[2] - robot.base_height_m)
            logged["costmap_s"] = t
        if res.step is not None:
            rerun.scalar("learning/loss", res.step.loss, t)
        rerun.scalar("cmd/v_mps", cmd[0], t)
        rerun.scalar("cmd/omega_radps", cmd[1], t)

    def cycle(cmd: tuple[float, float]) -> None:
        nonlocal odom, reason, t_sim
        out = world.step(cmd)
        t0 = time.perf_counter()
        res = arte.process(pose=out.odom_poses, imu=out.imu, scan=out.scan, extrinsic=extrinsic)
        t1 = time.perf_counter()
        stats["arte"].add((t1 - t0) * 1e3)
        drive.take(arte, res)
        if pricing is not None:
            t2 = time.perf_counter()
            priced = pricing.due_costmap(arte, out.time_s)
            if priced is not None:
                drive.fuse_prior(priced)
                stats["prior"].add((time.perf_counter() - t2) * 1e3)
        if len(out.imu):
            imu_t.append(out.imu.stamps_s)
            imu_a.append(out.imu.linear_acceleration)
            imu_w.append(out.imu.angular_velocity)
        odom = out.odom
        odom_xy.append((float(odom.position[0]), float(odom.position[1])))
        true_xy.append((float(out.true_pose.position[0]), float(out.true_pose.position[1])))
        t_sim = out.time_s
        if out.done:
            reason = out.reason
        if rerun is not None:
            log_cycle(rerun, out, res, cmd)
        for observer in observers:
            observer.cycle(out, res, arte)

    for observer in observers:
        observer.start(arte)
    try:
        # 1. wait for the first costmap
        t_start = world.time_s
        while reason is None and (world.time_s - t_start < cfg.settle_s or arte.costmap is None):
            cycle((0.0, 0.0))
            if world.time_s - t_start > cfg.settle_s + 5.0:
                raise InputError("no costmap after 5 s standing still: is the LiDAR on?")
        nav = drive.start()
        cmd = (0.0, 0.0)
        while reason is None:
            now = world.time_s
            if now - t_start > cfg.max_time_s:
                reason = "timeout"
                break
            c0 = time.perf_counter()
            cmd = drive.step(now, _odom_xy_yaw(odom))
            if rerun is not None and drive.replanned:
                rerun.plan(drive.path(), now, z_m=odom.position[2] - robot.base_height_m)
            cycle(cmd)
            stats["cycle"].add((time.perf_counter() - c0) * 1e3)
            if progress is not None:
                progress(world.time_s - t_start, cfg.max_time_s)
    finally:
        for observer in observers:
            observer.end(arte)
    stats["replan"], stats["track"] = nav.stats["replan"], nav.stats["track"]
    counts = drive.counts()
    assert reason is not None
    txy = np.asarray(true_xy, np.float64)
    imu = (
        ImuBatch(np.concatenate(imu_t), np.concatenate(imu_a), np.concatenate(imu_w))
        if imu_t
        else ImuBatch(np.zeros(0), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    )
    try:
        pmi = pmi_scores(imu, cfg.pmi).scores
    except InputError:  # a run too short to score
        pmi = {}
    timings = {
        k: {"p50": round(v.quantile(50.0), 3), "p95": round(v.quantile(95.0), 3), "n": v.count}
        for k, v in stats.items()
        if v.count
    }
    for k, v in arte.timings.items():
        if v.count:
            timings[f"arte.{k}"] = {
                "p50": round(v.quantile(50.0), 3),
                "p95": round(v.quantile(95.0), 3),
                "n": v.count,
            }
    return NavigationResult(
        success=reason == "goal",
        reason=reason,
        message=_MESSAGES.get(reason, reason),
        time_s=t_sim - t_start,
        path_length_m=float(np.hypot(*np.diff(txy, axis=0).T).sum()) if len(txy) > 1 else 0.0,
        goal_distance_m=float(math.hypot(txy[-1, 0] - gx, txy[-1, 1] - gy)),
        samples=int(arte.samples_seen),
        learning_steps=int(arte.step_count),
        replans=counts.replans,
        no_path_cycles=counts.no_path,
        robot_on_invalid=counts.robot_on_invalid,
        recovery=counts.recovery,
        boundary_xy=[(float(px), float(py)) for px, py in bound_world],
        pmi=pmi,
        timings_ms=timings,
        true_xy=txy,
        odom_xy=np.asarray(odom_xy, np.float64).reshape(-1, 2),
        imu=imu,
        costmap=drive.costmap(),
        odom_to_world=world.odom_to_world(),
        routes={k: [tuple(p) for p in v] for k, v in world.routes.items()},  # type: ignore[misc]
        goal_xy=(float(gx), float(gy)),
        start_xy=(float(true_xy[0][0]), float(true_xy[0][1])),
        settings={"navigate": _plain(asdict(cfg))},
    )


def _plain(obj: Any) -> Any:
    """asdict output made JSON-able (tuples to lists, inf/nan to strings)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def run_navigation(
    env: str,
    condition: str = "online",
    method: str = "eru",
    seed: int = 0,
    offline: str | os.PathLike[str] | None = None,
    config: NavigateConfig | None = None,
    cache_dir: str | Path = "runs/cache",
    progress: Callable[[float, float], None] | None = None,
    rerun: RerunLog | None = None,
    status: Callable[[str], None] | None = None,
    prior: PriorMap | None = None,
) -> NavigationResult:
    """`navigate` in a registered environment: builds the world and ARTE (the Off model from
    `offline`, or trained on the cached offline tour of the same env and seed); `rerun` and
    `prior` as in `navigate`. `status(line)` hears each stage as it starts (the offline tour
    of an empty cache takes a minute or more before the drive's first progress)."""
    from arte.sim import make_world  # the simulator (MuJoCo): only to build a world

    say = status or (lambda line: None)
    say(f"building {env}/{condition} (seed {seed})")
    world = make_world(env, condition, seed)
    acfg = replace(ArteConfig(method=method, seed=seed), robot=robot_geometry(world))
    configure_threads(acfg)
    off = None
    if method_of(method).needs_offline:
        if offline is not None:
            off = load_offline(offline)
        else:
            say(f"the Off model: the offline tour of {env} (seed {seed}) from {cache_dir}, or "
                "driven and cached now (about a minute)")  # fmt: skip
            off = cached_offline_model(env, seed, acfg, cache_dir=cache_dir)
    arte = Arte(acfg, off)
    say(f"driving to the goal ({method}, at most {(config or NavigateConfig()).max_time_s:g} s)")
    try:
        res = navigate(world, arte, config, seed=seed, progress=progress, rerun=rerun,
                       prior=prior)  # fmt: skip
    finally:
        arte.close()
    res.settings.update({"env": env, "condition": condition, "method": method, "seed": seed,
                         "prior_map": prior is not None})  # fmt: skip
    return res
