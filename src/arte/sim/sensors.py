"""The robot's sensors: LiDAR, IMU and odometry. Each owns its random stream and its state; each
reads the physics (`physics.py`) and adds its own noise.

Every sensor is built with its own `numpy.random.Generator` (`stream_rng(seed, STREAM)`, one
stream per sensor), and `reset(rng, ...)` restarts it: what one sensor draws never shifts what
another draws, so changing one sensor's settings leaves the others' samples as they were.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from arte.core.types import ImuBatch, PointCloud, Pose, quat_from_rpy
from arte.sim._lidar import bucket_tufts, cast_surface, cast_tufts, may_hit, pooled_top
from arte.sim.config import ImuConfig, LidarConfig, OdomConfig
from arte.sim.model import GROUND_RAY_GROUPS, VEGETATION_RAY_GROUPS
from arte.sim.physics import Physics
from arte.sim.terrain import Terrain

IMU_STREAM, LIDAR_STREAM, ODOM_STREAM = 101, 102, 103
"""Random streams of the sensors (the vegetation force's is `physics.VEGETATION_STREAM`)."""


# ------------------------------------------------------------------------------------- LiDAR


class Scan(NamedTuple):
    """One LiDAR scan and what the simulator knows of it.

    Attributes:
        cloud: the points in the "lidar" frame (misses and dropouts omitted).
        pose: the LiDAR's world pose at the scan instant (truth).
        labels: (N,) int8, 1 where a point is vegetation (truth).
        rays_cast: rays the caster traced; returns: points kept; dropouts: hits dropped.
    """

    cloud: PointCloud
    pose: Pose
    labels: npt.NDArray[np.int8]
    rays_cast: int
    returns: int
    dropouts: int


class Lidar:
    """A spinning multi-beam LiDAR (all rays of a scan at one instant).

    Two casters intersect the same triangles: "numba" (default) walks the surface grid and the
    bucketed tufts; "mujoco" uses `mj_multiRay` on the ray-only geometry (see docs/sim.md).
    Draws from its stream: per scan, the dropouts then the range noise of every ray.
    """

    TOP_CELL_M = 0.5  # cell of the ray-culling grids

    def __init__(self, config: LidarConfig, terrain: Terrain, rng: np.random.Generator) -> None:
        self.config = config
        self.terrain = terrain
        self.period_s = 1.0 / config.rate_hz
        self.directions = self._make_dirs()
        self._top_ground, self._top_canopy = self._top_grids()
        self._prepare_caster()
        self._is_veg_geom: npt.NDArray[np.int8] | None = None
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Restart: the first scan is due at time 0; draws from `rng` from now on."""
        self._rng = rng
        self._next_scan_s = 0.0
        self._last_pose: Pose | None = None
        self._last_labels: npt.NDArray[np.int8] = np.zeros(0, np.int8)

    @property
    def last_pose(self) -> Pose | None:
        """The LiDAR's world pose at the last scan (truth), None before the first."""
        return self._last_pose

    @property
    def last_labels(self) -> npt.NDArray[np.int8]:
        """Which points of the last scan are vegetation (truth)."""
        return self._last_labels

    def due(self, stamp_s: float) -> bool:
        """A scan is due at the state of time `stamp_s` (advance the schedule with `advance`)."""
        return stamp_s >= self._next_scan_s - 1e-9

    def advance(self) -> None:
        """The next scan is due one period after the current one."""
        self._next_scan_s += self.period_s

    def _make_dirs(self) -> npt.NDArray[np.float64]:
        c = self.config
        el = np.deg2rad(np.linspace(c.min_elevation_deg, c.max_elevation_deg, c.beams))
        az = np.linspace(0.0, 2 * np.pi, c.azimuths, endpoint=False)
        e, a = np.meshgrid(el, az, indexing="ij")
        d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
        return np.ascontiguousarray(d.reshape(-1, 3))

    def _top_grids(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Upper bounds of the visible surface and of the vegetation (tufts included) per 0.5 m
        cell, grown by one cell: the LiDAR's ray culling (see _lidar.py)."""
        t = self.terrain
        res = t.params.resolution_m
        ground = pooled_top(t.smooth_height.astype(np.float64) + 0.02, res, self.TOP_CELL_M)
        if not len(t.tufts):
            return ground, None
        canopy = np.full(t.smooth_height.shape, -np.inf)
        has = t.vegetation >= 0
        canopy[has] = (t.smooth_height + t.canopy_m)[has]
        # tufts may sit off their cell and stick out of the canopy by up to their size
        size = float(t.tufts[:, 3].max())
        grow = max(1, math.ceil(size / res))
        canopy = ndimage.maximum_filter(canopy, size=2 * grow + 1, mode="nearest") + size
        return ground, pooled_top(canopy, res, self.TOP_CELL_M)

    def _prepare_caster(self) -> None:
        """Arrays of the numba caster: the same triangles as the MuJoCo ray meshes."""
        t = self.terrain
        p = t.params
        step = round(p.ray_resolution_m / p.resolution_m)
        z = np.ascontiguousarray(t.smooth_height[::step, ::step], dtype=np.float64)
        self._surf_z = z
        self._surf_max = np.maximum(
            np.maximum(z[:-1, :-1], z[:-1, 1:]), np.maximum(z[1:, 1:], z[1:, :-1])
        )
        hx, hy = t.half_extent_m
        self._surf_origin = (-hx, -hy)
        cell = 0.5
        rows, cols = math.ceil(2 * hy / cell), math.ceil(2 * hx / cell)
        self._tuft_grid = (rows, cols, cell)
        tufts = np.ascontiguousarray(t.tufts, dtype=np.float64)
        self._tufts = tufts
        self._tuft_start, self._tuft_items, self._tuft_top = bucket_tufts(
            tufts, -hx, -hy, cell, rows, cols
        )

    def _cast_numba(
        self, origin: np.ndarray, vec: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, int]:
        c = self.config
        n = len(vec)
        dist = np.empty(n)
        x0, y0 = self._surf_origin
        cast_surface(
            origin,
            vec,
            self._surf_z,
            x0,
            y0,
            self.terrain.params.ray_resolution_m,
            self._surf_max,
            c.max_range_m,
            dist,
        )
        if not len(self._tufts):
            return dist, np.zeros(n, np.int8), n
        vdist = np.empty(n)
        rows, cols, cell = self._tuft_grid
        cast_tufts(
            origin,
            vec,
            self._tufts,
            self._tuft_start,
            self._tuft_items,
            rows,
            cols,
            x0,
            y0,
            cell,
            self._tuft_top,
            np.minimum(dist, c.vegetation_range_m),
            vdist,
        )
        veg = vdist < dist
        return np.where(veg, vdist, dist), veg.astype(np.int8), 2 * n

    def _cast_mujoco(
        self, physics: Physics, origin: np.ndarray, vec: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, int]:
        c = self.config
        d, b = physics.data, physics.built
        if self._is_veg_geom is None:
            is_veg = np.zeros(physics.model.ngeom, np.int8)
            is_veg[list(b.ray_vegetation_geoms)] = 1
            self._is_veg_geom = is_veg
        n = len(vec)
        cast = 0
        geomid = np.full(n, -1, np.int32)
        dist = np.full(n, np.inf)
        hx, hy = self.terrain.half_extent_m
        x0, y0 = (
            -hx - self.terrain.params.resolution_m / 2,
            -hy - self.terrain.params.resolution_m / 2,
        )
        # Pass 1: the surface and rocks, for the rays that may reach them.
        # Pass 2: the vegetation, for the rays that pass through a canopy before the ground.
        for groups, top, reach in (
            (GROUND_RAY_GROUPS, self._top_ground, c.max_range_m),
            (VEGETATION_RAY_GROUPS, self._top_canopy, c.vegetation_range_m),
        ):
            if top is None:
                continue
            t_max = np.minimum(dist, reach)
            cand = np.empty(n, np.bool_)
            may_hit(origin, vec, t_max, top, x0, y0, self.TOP_CELL_M, c.min_range_m, cand)
            sel = np.flatnonzero(cand)
            cast += int(sel.size)
            if sel.size == 0:
                continue
            sub_vec = np.ascontiguousarray(vec[sel]).ravel()
            gid = np.empty(sel.size, np.int32)
            gdist = np.empty(sel.size)
            mujoco.mj_multiRay(
                physics.model,
                d,
                origin,
                sub_vec,
                groups,
                True,
                b.base_body,
                gid,
                gdist,
                None,
                sel.size,
                reach,
            )
            better = (gid >= 0) & (gdist <= reach) & (gdist < dist[sel])
            geomid[sel[better]] = gid[better]
            dist[sel[better]] = gdist[better]
        labels = np.where(geomid >= 0, self._is_veg_geom[np.maximum(geomid, 0)], 0).astype(np.int8)
        return dist, labels, cast

    def scan(self, physics: Physics) -> Scan:
        """Scan now (the state of `physics`, stamped one timestep before its time)."""
        c = self.config
        d, b = physics.data, physics.built
        rot = d.site_xmat[b.lidar_site].reshape(3, 3)
        origin = d.site_xpos[b.lidar_site].copy()
        vec = np.ascontiguousarray(self.directions @ rot.T)
        n = len(vec)
        if c.caster == "mujoco":
            dist, labels, cast = self._cast_mujoco(physics, origin, vec)
        else:
            dist, labels, cast = self._cast_numba(origin, vec)
        hit = np.isfinite(dist) & (dist >= c.min_range_m) & (dist <= c.max_range_m)
        drop = self._rng.random(n) < c.dropout_prob
        noise = self._rng.normal(0.0, c.range_noise_m, n)
        keep = hit & ~drop
        rng_m = dist[keep] + noise[keep]
        pts = (self.directions[keep] * rng_m[:, None]).astype(np.float32)
        stamp = float(d.time) - physics.model.opt.timestep
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[b.lidar_site])
        position = (float(origin[0]), float(origin[1]), float(origin[2]))
        orientation = (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3]))
        pose = Pose(position, orientation, stamp)
        self._last_pose = pose
        self._last_labels = labels[keep]
        return Scan(
            PointCloud(pts, "lidar", stamp),
            pose,
            self._last_labels,
            cast,
            int(keep.sum()),
            int((hit & drop).sum()),
        )


# --------------------------------------------------------------------------------------- IMU


class Imu:
    """Accelerometer and gyro: the physics' readings plus white noise, a random initial bias and
    a bias random walk. Draws from its stream: the two initial biases at `reset`, then per batch
    the two walks and the two white noises."""

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Restart with fresh initial biases drawn from `rng`."""
        c = self.config
        self._rng = rng
        self._acc_bias = rng.normal(0.0, c.accel_bias_std, 3)
        self._gyro_bias = rng.normal(0.0, c.gyro_bias_std, 3)

    @property
    def accel_bias(self) -> npt.NDArray[np.float64]:
        """(3,) the accelerometer's current bias (a copy)."""
        return self._acc_bias.copy()

    @property
    def gyro_bias(self) -> npt.NDArray[np.float64]:
        """(3,) the gyro's current bias (a copy)."""
        return self._gyro_bias.copy()

    def measure(self, stamps: np.ndarray, acc: np.ndarray, gyr: np.ndarray) -> ImuBatch:
        """The batch of `stamps` (N,) from the true specific force `acc` and rate `gyr` (N, 3)."""
        n = len(stamps)
        ic = self.config
        rng = self._rng
        dt = 1.0 / ic.rate_hz
        acc_walk = np.cumsum(rng.normal(0.0, ic.accel_bias_walk * math.sqrt(dt), (n, 3)), axis=0)
        gyr_walk = np.cumsum(rng.normal(0.0, ic.gyro_bias_walk * math.sqrt(dt), (n, 3)), axis=0)
        acc_bias = self._acc_bias + acc_walk
        gyr_bias = self._gyro_bias + gyr_walk
        if n:
            self._acc_bias = acc_bias[-1].copy()
            self._gyro_bias = gyr_bias[-1].copy()
        a = acc + acc_bias + rng.normal(0.0, ic.accel_noise_std, (n, 3))
        g = gyr + gyr_bias + rng.normal(0.0, ic.gyro_noise_std, (n, 3))
        return ImuBatch(stamps.astype(np.float64), a.astype(np.float32), g.astype(np.float32))


# ---------------------------------------------------------------------------------- odometry


class Odometry:
    """Planar dead reckoning of the true body-frame velocity (scale error, yaw-rate bias, white
    noise), published in the odom frame, whose origin is the episode's start (planar x, y, yaw);
    z, roll and pitch come from the truth. Draws from its stream: two normals per period."""

    def __init__(self, config: OdomConfig, rng: np.random.Generator, start: Pose) -> None:
        self.config = config
        self.reset(rng, start)

    def reset(self, rng: np.random.Generator, start: Pose) -> None:
        """Restart at the true pose `start` (the odom frame's origin); draws from `rng`."""
        self._rng = rng
        # Dead reckoning runs in the world frame from the true start; it is published in the
        # odom frame, whose origin is the start (planar x, y, yaw), as a robot's odometry starts.
        self._xy = np.array(start.position[:2])
        self._yaw = start.yaw_rad
        self._prev_true_yaw = self._yaw
        x0, y0, _ = start.position
        self._origin = Pose((x0, y0, 0.0), quat_from_rpy(0.0, 0.0, self._yaw))
        self._origin_inv = self._origin.inverse()
        self.publish(start)

    @property
    def origin(self) -> Pose:
        """World pose of the odom frame's origin (where the episode started; planar)."""
        return self._origin

    @property
    def pose(self) -> Pose:
        """The latest published odometry pose (odom frame)."""
        return self._last

    def to_world(self) -> Pose:
        """world_T_odom at the latest published pose (truth: includes the drift so far)."""
        return self._last_true.compose(self._last.inverse())

    def integrate(self, yaw: float, vx: float, vy: float, dt: float) -> None:
        """Dead-reckon one period `dt` of the true yaw `yaw` and world velocity (vx, vy)."""
        oc = self.config
        dyaw = math.remainder(yaw - self._prev_true_yaw, 2 * math.pi)
        self._prev_true_yaw = yaw
        c, s = math.cos(yaw), math.sin(yaw)
        noise_v, noise_w = self._rng.normal(0.0, 1.0, 2)
        fwd = (c * vx + s * vy) * (1 + oc.scale_error) + oc.speed_noise_std * noise_v
        lat = (-s * vx + c * vy) * (1 + oc.scale_error)
        self._yaw += dyaw + (oc.yaw_rate_bias_radps + oc.yaw_rate_noise_std * noise_w) * dt
        co, so = math.cos(self._yaw), math.sin(self._yaw)
        self._xy += dt * np.array([co * fwd - so * lat, so * fwd + co * lat])

    def pose_of(self, true: Pose) -> Pose:
        """The odometry of the state `true`: dead-reckoned x, y, yaw in the odom frame; z,
        roll and pitch from the truth."""
        roll, pitch, _ = true.rpy
        dead = Pose(
            (float(self._xy[0]), float(self._xy[1]), true.position[2]),
            quat_from_rpy(roll, pitch, self._yaw),
            true.stamp_s,
        )
        return self._origin_inv.compose(dead)

    def publish(self, true: Pose) -> Pose:
        """Publish the odometry of the state `true` (it becomes `pose`) and return it."""
        self._last = self.pose_of(true)
        self._last_true = true
        return self._last
