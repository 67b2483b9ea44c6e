"""Ground truth: the cost the robot *feels* at a place, measured by driving it there.

A probe drops the robot in a copy of the world (same terrain and physics, LiDAR off) a run-up
before the place, drives it straight across the place at a fixed speed, and applies a measure to
the IMU samples taken while the base was over the place. Later issues score costmaps against
these values, something the paper could not do on real ground.

The default measure is the vertical-acceleration RMS with gravity removed (`vertical_acc_rms`);
the learning issue's C_r measure can be passed instead (any callable ImuBatch -> float).

Values: finite for a place the robot crossed; +inf where it could not (it got stuck, flipped or
did not reach the place in time: a rock); NaN for a place too close to the world's edge.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.errors import ConfigError, InputError
from arte.core.limits import MAX_SPEED_MPS, check_number
from arte.core.types import GridSpec, ImuBatch, Pose
from arte.sim.config import LidarConfig, OdomConfig
from arte.sim.world import SimWorld

Measure = Callable[[ImuBatch], float]


def vertical_acc_rms(imu: ImuBatch) -> float:
    """RMS (m/s^2) of the body-z specific force about its mean.

    Removing the mean removes gravity (its projection on the body's z axis is constant over a
    short, straight crossing) and any steady acceleration; what remains is the vibration and
    the shocks the ground gives. NaN for fewer than 2 samples.
    """
    if len(imu) < 2:
        return math.nan
    az = imu.linear_acceleration[:, 2].astype(np.float64)
    return float(np.sqrt(np.mean((az - az.mean()) ** 2)))


@dataclass(frozen=True, slots=True)
class ProbeConfig:
    """How a place is probed.

    Attributes:
        speed_mps: driving speed across the place.
        run_up_m: straight run before the measured stretch (the robot reaches its speed).
        length_m: measured stretch, centred on the place (the paper's patch is 0.5 m; a longer
            stretch averages more samples).
        settle_s: rest after the drop, before driving.
        timeout_factor: give up (+inf) after this many times the nominal crossing time.
        edge_margin_m: places closer than this to the world's edge are NaN.
    """

    speed_mps: float = 0.8
    run_up_m: float = 1.5
    length_m: float = 1.0
    settle_s: float = 0.3
    timeout_factor: float = 3.0
    edge_margin_m: float = 3.5

    def __post_init__(self) -> None:
        for name in ("speed_mps", "length_m", "timeout_factor"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"ProbeConfig.{name} must be > 0, got {v!r}")
        for name in ("run_up_m", "settle_s", "edge_margin_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"ProbeConfig.{name} must be >= 0, got {v!r}")
        # Limits (docs/settings.md): speed at most 100 m/s, lengths at most 1 km, settle at
        # most an hour, timeout factor at most 1000
        check_number("ProbeConfig", "speed_mps", self.speed_mps, lo=0, lo_open=True,
                     hi=MAX_SPEED_MPS)  # fmt: skip
        for name in ("run_up_m", "length_m", "edge_margin_m"):
            check_number("ProbeConfig", name, getattr(self, name), lo=0, hi=1000.0)
        check_number("ProbeConfig", "settle_s", self.settle_s, lo=0, hi=3600.0)
        check_number("ProbeConfig", "timeout_factor", self.timeout_factor, lo=0, lo_open=True,
                     hi=1000.0)  # fmt: skip


def probe_world(world: SimWorld) -> SimWorld:
    """A copy of `world` for probing: same terrain and physics, no LiDAR, exact odometry."""
    config = dataclasses.replace(
        world.config,
        lidar=dataclasses.replace(world.config.lidar, enabled=False),
        odom=OdomConfig(0.0, 0.0, 0.0, 0.0),
        max_time_s=0.0,
    )
    # the goal is moved out of the world: probing near it must not end the episode
    return SimWorld(
        world.terrain,
        world.start,
        (1e9, 1e9),
        config,
        world.seed,
        world.name,
        world.routes,
        built=world.built_model,
    )


def _line_command(
    pose: Pose, ox: float, oy: float, yaw: float, speed: float
) -> tuple[float, float]:
    """Follow the line through (ox, oy) with heading `yaw`: steer on heading and offset errors."""
    x, y, _ = pose.position
    lateral = -math.sin(yaw) * (x - ox) + math.cos(yaw) * (y - oy)
    heading = math.remainder(pose.yaw_rad - yaw, 2 * math.pi)
    return speed, max(-1.0, min(1.0, -1.5 * heading - 1.0 * lateral))


def probe_point(
    world: SimWorld,
    x: float,
    y: float,
    yaw_rad: float = 0.0,
    config: ProbeConfig | None = None,
    measure: Measure = vertical_acc_rms,
) -> float:
    """Felt cost of crossing (x, y) heading `yaw_rad`, measured in `world` (which it resets).

    Pass a world from `probe_world` (no LiDAR, no goal inside the world: any end of the
    episode before the place is crossed gives +inf).
    """
    cfg = config or ProbeConfig()
    hx, hy = world.terrain.half_extent_m
    if abs(x) > hx - cfg.edge_margin_m or abs(y) > hy - cfg.edge_margin_m:
        return math.nan
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    back = cfg.run_up_m + cfg.length_m / 2
    sx, sy = x - back * c, y - back * s
    world.reset(start=(sx, sy, yaw_rad), settle_s=cfg.settle_s)
    nominal = (back + cfg.length_m / 2) / cfg.speed_mps
    t_end = cfg.timeout_factor * nominal + 1.0
    pieces: list[ImuBatch] = []
    pose = world.pose
    while True:
        out = world.step(_line_command(pose, sx, sy, yaw_rad, cfg.speed_mps))
        pose = out.true_pose
        px, py, _ = out.true_pose.position
        along = (px - x) * c + (py - y) * s
        if abs(along) <= cfg.length_m / 2:
            pieces.append(out.imu)
        if along > cfg.length_m / 2:
            break
        if out.done or out.time_s > t_end:
            return math.inf
    return float(measure(ImuBatch.concatenate(pieces)))


def felt_cost_map(
    env: str | SimWorld,
    condition: str = "online",
    places: GridSpec | npt.ArrayLike | None = None,
    seed: int = 0,
    yaw_rad: float = 0.0,
    config: ProbeConfig | None = None,
    measure: Measure = vertical_acc_rms,
    progress: Callable[[int, int], None] | None = None,
) -> npt.NDArray[np.float32]:
    """Felt cost of many places of a world.

    Args:
        env: a registered environment name (built with `condition` and `seed`) or a SimWorld.
        places: a GridSpec (every cell centre; result (rows, cols)) or (N, 2) world points
            (result (N,)).
        yaw_rad: heading of every crossing.
        measure: ImuBatch -> float (default `vertical_acc_rms`).
        progress: called with (done, total) after each place.
    """
    if isinstance(env, SimWorld):
        base = env
    else:
        from arte.sim.envs import make_world

        base = make_world(env, condition, seed, lidar=LidarConfig(enabled=False))
    world = probe_world(base)
    if places is None:
        raise InputError("felt_cost_map needs places: a GridSpec or (N, 2) points")
    if isinstance(places, GridSpec):
        gx, gy = places.cell_centers()
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        shape: tuple[int, ...] = places.shape
    else:
        pts = np.asarray(places, np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise InputError(f"places must be a GridSpec or (N, 2) points, got shape {pts.shape}")
        shape = (len(pts),)
    out = np.empty(len(pts), np.float32)
    for i, (px, py) in enumerate(pts):
        out[i] = probe_point(world, float(px), float(py), yaw_rad, config, measure)
        if progress is not None:
            progress(i + 1, len(pts))
    return out.reshape(shape)


@dataclass(frozen=True, slots=True)
class RouteDrive:
    """What driving a route gave: the IMU, the poses (one per control period) and the end."""

    imu: ImuBatch
    poses: tuple[Pose, ...]
    reason: str | None
    completed: bool


def drive_route(
    world: SimWorld,
    route: Sequence[tuple[float, float]],
    speed_mps: float = 0.8,
    lookahead_m: float = 1.0,
    max_time_s: float | None = None,
) -> RouteDrive:
    """Drive `route` (a polyline from the robot's position) with pure pursuit; world is reset.

    Completed when the base comes within 0.5 m of the last vertex (or ends the episode at the
    world's goal when the route ends there).
    """
    pts = np.asarray(route, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise InputError(f"route must be (N >= 2, 2) points, got {pts.shape}")
    yaw0 = math.atan2(pts[1, 1] - pts[0, 1], pts[1, 0] - pts[0, 0])
    world.reset(start=(pts[0, 0], pts[0, 1], yaw0))
    length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    limit = max_time_s if max_time_s is not None else 3.0 * length / speed_mps + 10.0
    from arte.sim.terrain import densify

    dense = densify(pts, 0.1)
    idx = 0
    pieces: list[ImuBatch] = []
    poses: list[Pose] = []
    pose = world.pose
    while True:
        x, y, _ = pose.position
        d = np.hypot(dense[idx:, 0] - x, dense[idx:, 1] - y)
        idx += int(np.argmin(d[:50]))
        if math.hypot(pts[-1, 0] - x, pts[-1, 1] - y) < 0.5:
            return RouteDrive(ImuBatch.concatenate(pieces), tuple(poses), None, True)
        ahead = idx
        while (
            ahead < len(dense) - 1
            and math.hypot(dense[ahead, 0] - x, dense[ahead, 1] - y) < lookahead_m
        ):
            ahead += 1
        tx, ty = dense[ahead]
        alpha = math.remainder(math.atan2(ty - y, tx - x) - pose.yaw_rad, 2 * math.pi)
        omega = 2.0 * speed_mps * math.sin(alpha) / lookahead_m
        v = speed_mps if abs(alpha) < 1.0 else 0.2 * speed_mps
        out = world.step((v, omega))
        pieces.append(out.imu)
        poses.append(out.true_pose)
        pose = out.true_pose
        if out.done:
            done = out.reason == "goal" and math.dist(world.goal, tuple(pts[-1])) < 1e-6
            return RouteDrive(ImuBatch.concatenate(pieces), tuple(poses), out.reason, done)
        if out.time_s > limit:
            return RouteDrive(ImuBatch.concatenate(pieces), tuple(poses), "timeout", False)
