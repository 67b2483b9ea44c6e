"""SimWorld: a Husky-like robot driving on a generated terrain, with IMU, LiDAR and odometry.

Timing convention: MuJoCo evaluates sensors and body poses at the start of each physics step,
so after a step the outputs describe the state one timestep earlier; every output (IMU sample,
scan, pose) is stamped with that state's time. IMU samples are the mean of the physics steps in
their sample period (a real IMU's decimation filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from arte.core.errors import ConfigError, InputError, SimulationError
from arte.core.types import ImuBatch, PointCloud, Pose, quat_from_rpy
from arte.sim._lidar import bucket_tufts, cast_surface, cast_tufts, may_hit, pooled_top
from arte.sim._tyre import tyre_wrench, vegetation_engagement
from arte.sim.config import SimConfig
from arte.sim.model import GROUND_RAY_GROUPS, VEGETATION_RAY_GROUPS, BuiltModel, build_model
from arte.sim.terrain import Terrain

# Random stream identifiers of the sensors and forces (terrain streams are in terrain.py).
_S_IMU, _S_LIDAR, _S_ODOM, _S_VEG = 101, 102, 103, 104
_OU_TIME_S = 0.02  # correlation time of the stem-impact force
_VIB_AXIS_WEIGHT = np.array([0.6, 0.6, 1.0])  # stems push more up/down than sideways


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (N, 3) arrays (np.cross is slow on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class StepResult(NamedTuple):
    """What one control period produced: what a robot's stack gives, plus the truth.

    Everything but `true_pose` is what a robot has: feed `imu`, `scan` and `odom_poses` to ARTE
    (with the base -> LiDAR extrinsic `SimWorld.lidar_extrinsic`). `true_pose` is the
    simulator's ground truth: it scores, it never feeds the loop.

    Attributes:
        imu: every IMU sample of the period (body frame; specific force incl. gravity).
        scan: the LiDAR scan taken in this period (points in the "lidar" frame), or None.
        odom_poses: the odometry messages of the period (base pose in the "odom" frame, at
            `OdomConfig.rate_hz`, and one at each scan instant), oldest first; may be empty
            when the odometry is slower than the control period.
        odom: the latest odometry pose so far (the last of `odom_poses` when there is one).
        true_pose: ground-truth pose of the base (world frame) at the end of the period.
        time_s: simulated time at the end of the period.
        done: the episode has ended; `reason` says why.
        reason: "goal", "left_world", "flipped", "stuck", "timeout", "unstable" or None.
    """

    imu: ImuBatch
    scan: PointCloud | None
    odom_poses: tuple[Pose, ...]
    odom: Pose
    true_pose: Pose
    time_s: float
    done: bool
    reason: str | None


@dataclass(slots=True)
class SimStats:
    """Counters of one episode (reset by `reset()`)."""

    control_steps: int = 0
    physics_steps: int = 0
    clipped_commands: int = 0
    imu_samples: int = 0
    scans: int = 0
    lidar_returns: int = 0
    lidar_dropouts: int = 0
    rays_cast: int = 0
    vegetation_time_s: float = 0.0
    sim_time_s: float = 0.0


class SimWorld:
    """One robot on one terrain. Build it with `arte.sim.make_world`.

    Attributes:
        name: environment and condition, e.g. "env2/online".
        terrain: the generated terrain.
        config: robot, sensors and episode settings.
        start: (x, y, yaw_rad) of the start; goal: (x, y).
        routes: named reference routes (polylines) of the environment, for studies and tests.
        stats: counters of the current episode.
    """

    def __init__(
        self,
        terrain: Terrain,
        start: tuple[float, float, float],
        goal: tuple[float, float],
        config: SimConfig | None = None,
        seed: int = 0,
        name: str = "custom",
        routes: dict[str, tuple[tuple[float, float], ...]] | None = None,
        built: BuiltModel | None = None,
    ) -> None:
        self.name = name
        self.terrain = terrain
        self.config = config or SimConfig()
        self.seed = int(seed)
        self.start = (float(start[0]), float(start[1]), float(start[2]))
        self.goal = (float(goal[0]), float(goal[1]))
        self.routes = dict(routes or {})
        if not terrain.inside(self.start[0], self.start[1], self.config.world_margin_m):
            raise InputError(f"start {self.start[:2]} lies outside the terrain")
        self.robot = self.config.robot
        self._built = built or build_model(
            terrain, self.robot, self.config.timestep_s, self._pose_at(*self.start)
        )
        self.model: mujoco.MjModel = self._built.model
        if abs(self.model.opt.timestep - self.config.timestep_s) > 1e-12:
            raise ConfigError(
                f"the shared model steps {self.model.opt.timestep} s, the config {self.config.timestep_s} s"
            )
        self.data = mujoco.MjData(self.model)
        self._lidar_dirs = self._make_lidar_dirs()
        self._top_ground, self._top_canopy = self._top_grids()
        self._prepare_caster()
        self._veg_tables()
        self.stats = SimStats()
        self._done: str | None = None
        self.reset()

    # ----------------------------------------------------------------- construction helpers

    def fork(self, seed: int | None = None) -> SimWorld:
        """A copy of this world (same compiled model, fresh state and noise streams)."""
        return SimWorld(
            self.terrain,
            self.start,
            self.goal,
            self.config,
            self.seed if seed is None else seed,
            self.name,
            self.routes,
            built=self._built,
        )

    def _make_lidar_dirs(self) -> npt.NDArray[np.float64]:
        c = self.config.lidar
        el = np.deg2rad(np.linspace(c.min_elevation_deg, c.max_elevation_deg, c.beams))
        az = np.linspace(0.0, 2 * np.pi, c.azimuths, endpoint=False)
        e, a = np.meshgrid(el, az, indexing="ij")
        d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
        return np.ascontiguousarray(d.reshape(-1, 3))

    _TOP_CELL_M = 0.5

    def _top_grids(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Upper bounds of the visible surface and of the vegetation (tufts included) per 0.5 m
        cell, grown by one cell: the LiDAR's ray culling (see _lidar.py)."""
        t = self.terrain
        res = t.params.resolution_m
        ground = pooled_top(t.smooth_height.astype(np.float64) + 0.02, res, self._TOP_CELL_M)
        if not len(t.tufts):
            return ground, None
        canopy = np.full(t.smooth_height.shape, -np.inf)
        has = t.vegetation >= 0
        canopy[has] = (t.smooth_height + t.canopy_m)[has]
        # tufts may sit off their cell and stick out of the canopy by up to their size
        size = float(t.tufts[:, 3].max())
        grow = max(1, math.ceil(size / res))
        canopy = ndimage.maximum_filter(canopy, size=2 * grow + 1, mode="nearest") + size
        return ground, pooled_top(canopy, res, self._TOP_CELL_M)

    def _veg_tables(self) -> None:
        vts = self.terrain.params.vegetations
        self._veg_drag = np.array([v.drag_nspm3 * v.density for v in vts] + [0.0])
        self._veg_vib = np.array([v.vibration_npm2 * v.density for v in vts] + [0.0])
        self._has_veg = bool(len(vts)) and bool((self.terrain.vegetation >= 0).any())
        r = self.robot
        fx = np.array([-1, 0, 1]) * r.length_m / 3
        fy = np.array([-1, 0, 1]) * r.width_m / 3
        px, py = np.meshgrid(fx, fy)
        zb = r.ground_clearance_m - r.wheel_radius_m
        self._foot = np.stack([px.ravel(), py.ravel(), np.full(9, zb)], axis=1)
        self._veg_apply_point = np.array([0.4 * r.length_m, 0.0, zb + 0.05])
        b = self._built
        self._wheel_of = np.full(self.model.ngeom, -1, np.int64)
        for i, g in enumerate(b.wheel_geoms):
            self._wheel_of[g] = i
        self._mu_of = np.asarray(b.ground_friction, np.float64)
        self._wheel_body_arr = np.asarray(b.wheel_bodies, np.int64)
        self._root_of = np.asarray(self.model.body_rootid, np.int64)
        self._tyre_out = np.zeros((4, 6))
        self._is_veg_geom = np.zeros(self.model.ngeom, np.int8)
        self._is_veg_geom[list(b.ray_vegetation_geoms)] = 1

    def _pose_at(self, x: float, y: float, yaw: float) -> Pose:
        z = float(self.terrain.height_at(x, y)) + self.config.robot.wheel_radius_m + 0.03
        return Pose((x, y, z), quat_from_rpy(0.0, 0.0, yaw))

    # ----------------------------------------------------------------------------- episode

    def reset(self, start: tuple[float, float, float] | None = None, settle_s: float = 0.5) -> Pose:
        """Start a new episode at `start` (x, y, yaw; default the world's start); returns the pose.

        The robot is dropped onto the ground and left to settle for `settle_s` (not recorded);
        time then restarts at 0. Noise streams restart from the seed: the same seed and the same
        commands give the same episode.
        """
        x, y, yaw = (
            self.start if start is None else (float(start[0]), float(start[1]), float(start[2]))
        )
        if not self.terrain.inside(x, y, self.config.world_margin_m):
            raise InputError(f"start ({x}, {y}) lies outside the terrain")
        m, d, b = self.model, self.data, self._built
        mujoco.mj_resetData(m, d)
        pose = self._pose_at(x, y, yaw)
        d.qpos[b.base_qpos : b.base_qpos + 3] = pose.position
        d.qpos[b.base_qpos + 3 : b.base_qpos + 7] = pose.orientation
        d.ctrl[:] = 0.0
        d.xfrc_applied[:] = 0.0
        for _ in range(round(settle_s / m.opt.timestep)):
            self._tyre_forces()
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        seed = self.seed
        self._rng_imu = np.random.default_rng([seed, _S_IMU])
        self._rng_lidar = np.random.default_rng([seed, _S_LIDAR])
        self._rng_odom = np.random.default_rng([seed, _S_ODOM])
        self._rng_veg = np.random.default_rng([seed, _S_VEG])
        ic = self.config.imu
        self._acc_bias = self._rng_imu.normal(0.0, ic.accel_bias_std, 3)
        self._gyro_bias = self._rng_imu.normal(0.0, ic.gyro_bias_std, 3)
        self._ou = np.zeros(3)
        self.stats = SimStats()
        self._done = None
        self._stuck_s = 0.0
        self._next_scan_s = 0.0
        self._last_pose = self._true_pose()
        # Dead reckoning runs in the world frame from the true start; it is published in the
        # odom frame, whose origin is the start (planar x, y, yaw), as a robot's odometry starts.
        self._odom_xy = np.array(self._last_pose.position[:2])
        self._odom_yaw = self._last_pose.yaw_rad
        self._prev_true_yaw = self._odom_yaw
        x0, y0, _ = self._last_pose.position
        self._odom_origin = Pose((x0, y0, 0.0), quat_from_rpy(0.0, 0.0, self._odom_yaw))
        self._odom_origin_inv = self._odom_origin.inverse()
        self._last_odom = self._odom_pose(self._last_pose)
        self._last_odom_true = self._last_pose
        self._imu_count = 0
        # Truth, for tests and scoring only (never in StepResult): the LiDAR's world pose at the
        # last scan, and which of its points are vegetation.
        self.last_lidar_pose: Pose | None = None
        self.last_scan_labels: npt.NDArray[np.int8] = np.zeros(0, np.int8)
        return self._last_pose

    @property
    def time_s(self) -> float:
        """Simulated time of the latest outputs."""
        return float(self.data.time)

    @property
    def built_model(self) -> BuiltModel:
        """The compiled model and its ids (shared by `fork` and the probe's copies)."""
        return self._built

    @property
    def pose(self) -> Pose:
        """Ground-truth base pose of the latest outputs."""
        return self._last_pose

    @property
    def done(self) -> str | None:
        """Why the episode ended, or None while it runs."""
        return self._done

    def height_at(self, x: float, y: float) -> float:
        """Ground (collision surface) height at world (x, y) in metres."""
        return float(self.terrain.height_at(x, y))

    def _true_pose(self) -> Pose:
        d, b = self.data, self._built
        return Pose(tuple(d.xpos[b.base_body]), tuple(d.xquat[b.base_body]), float(d.time))

    def _odom_pose(self, true: Pose) -> Pose:
        """The odometry of the state `true`: dead-reckoned x, y, yaw in the odom frame; z,
        roll and pitch from the truth."""
        roll, pitch, _ = true.rpy
        dead = Pose(
            (float(self._odom_xy[0]), float(self._odom_xy[1]), true.position[2]),
            quat_from_rpy(roll, pitch, self._odom_yaw),
            true.stamp_s,
        )
        return self._odom_origin_inv.compose(dead)

    @property
    def odom(self) -> Pose:
        """The latest odometry pose (odom frame)."""
        return self._last_odom

    @property
    def odom_origin(self) -> Pose:
        """World pose of the odom frame's origin (where the episode started; planar)."""
        return self._odom_origin

    @property
    def lidar_extrinsic(self) -> Pose:
        """Pose of the LiDAR in the base frame (base_link -> lidar in TF's terms)."""
        return Pose(tuple(self.robot.lidar_mount_m))  # type: ignore[arg-type]

    def odom_to_world(self) -> Pose:
        """The transform world_T_odom now (truth: it includes the odometry's drift so far).

        A point p in the odom frame lies at `odom_to_world().transform_points(p)` in the world.
        For scoring only; nothing of it may feed the loop.
        """
        return self._last_odom_true.compose(self._last_odom.inverse())

    # ------------------------------------------------------------------------------ stepping

    def _clip_command(self, command: tuple[float, float]) -> tuple[float, float]:
        try:
            v, w = (float(c) for c in command)
        except (TypeError, ValueError) as exc:
            raise InputError(f"command must be (v_mps, omega_radps), got {command!r}") from exc
        if not (math.isfinite(v) and math.isfinite(w)):
            raise InputError(f"command must be finite, got {command!r}")
        r = self.robot
        vc = min(max(v, -r.max_speed_mps), r.max_speed_mps)
        wc = min(max(w, -r.max_yaw_rate_radps), r.max_yaw_rate_radps)
        if vc != v or wc != w:
            self.stats.clipped_commands += 1
        return vc, wc

    def _vegetation_force(self) -> None:
        """Drag and stem-impact vibration on the chassis while it is inside vegetation."""
        d, b, t = self.data, self._built, self.terrain
        rot = d.xmat[b.base_body].reshape(3, 3)
        pos = d.xpos[b.base_body]
        pts = self._foot @ rot.T + pos
        hx, hy = t.half_extent_m
        r = self.robot
        drag, vib, area = vegetation_engagement(
            pts,
            t.vegetation,
            t.smooth_height,
            t.canopy_m,
            hx,
            hy,
            t.params.resolution_m,
            self._veg_drag,
            self._veg_vib,
            r.width_m / 3,
            r.chassis_height_m,
            r.ground_clearance_m,
        )
        if area <= 0.0:
            d.xfrc_applied[b.base_body] = 0.0
            self._ou[:] = 0.0
            return
        vel = d.qvel[b.base_qvel : b.base_qvel + 3].copy()
        vel[2] = 0.0
        speed = float(np.hypot(vel[0], vel[1]))
        dt = 1.0 / self.config.imu.rate_hz
        a = math.exp(-dt / _OU_TIME_S)
        self._ou = a * self._ou + math.sqrt(1 - a * a) * self._rng_veg.standard_normal(3)
        force = -drag * vel + vib * speed * _VIB_AXIS_WEIGHT * self._ou
        point = rot @ self._veg_apply_point + pos
        torque = _cross((point - d.xipos[b.base_body])[None, :], force[None, :])[0]
        d.xfrc_applied[b.base_body, :3] = force
        d.xfrc_applied[b.base_body, 3:] = torque
        self.stats.vegetation_time_s += dt

    def _tyre_forces(self) -> None:
        """Tyre model: regularised Coulomb friction at each wheel contact, weaker sideways.

        Reads each wheel contact's normal force and the slip velocity of the wheel's material
        point there; writes the friction forces into the wheels' `xfrc_applied` (MuJoCo's own friction is off
        for these contacts, condim 1).
        """
        d, b = self.data, self._built
        nc = d.ncon
        if nc == 0:
            d.xfrc_applied[self._wheel_body_arr] = 0.0
            return
        con = d.contact
        r = self.robot
        tyre_wrench(
            con.geom,
            con.efc_address,
            d.efc_force,
            con.pos,
            con.frame,
            d.cvel,
            d.subtree_com,
            d.xipos,
            np.ascontiguousarray(d.xmat[b.base_body].reshape(3, 3)[:, 0]),
            self._wheel_of,
            self._mu_of,
            self._wheel_body_arr,
            self._root_of,
            r.lateral_friction_ratio,
            r.slip_speed_mps,
            self._tyre_out,
        )
        d.xfrc_applied[self._wheel_body_arr] = self._tyre_out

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

    def _cast_numba(self, origin: np.ndarray, vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.config.lidar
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
        self.stats.rays_cast += n
        if not len(self._tufts):
            return dist, np.zeros(n, np.int8)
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
        self.stats.rays_cast += n
        veg = vdist < dist
        return np.where(veg, vdist, dist), veg.astype(np.int8)

    def _cast_mujoco(self, origin: np.ndarray, vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.config.lidar
        d, b = self.data, self._built
        n = len(vec)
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
            may_hit(origin, vec, t_max, top, x0, y0, self._TOP_CELL_M, c.min_range_m, cand)
            sel = np.flatnonzero(cand)
            self.stats.rays_cast += int(sel.size)
            if sel.size == 0:
                continue
            sub_vec = np.ascontiguousarray(vec[sel]).ravel()
            gid = np.empty(sel.size, np.int32)
            gdist = np.empty(sel.size)
            mujoco.mj_multiRay(
                self.model,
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
        return dist, labels

    def _scan(self) -> tuple[PointCloud, Pose]:
        c = self.config.lidar
        d, b = self.data, self._built
        rot = d.site_xmat[b.lidar_site].reshape(3, 3)
        origin = d.site_xpos[b.lidar_site].copy()
        vec = np.ascontiguousarray(self._lidar_dirs @ rot.T)
        n = len(vec)
        if c.caster == "mujoco":
            dist, labels = self._cast_mujoco(origin, vec)
        else:
            dist, labels = self._cast_numba(origin, vec)
        hit = np.isfinite(dist) & (dist >= c.min_range_m) & (dist <= c.max_range_m)
        drop = self._rng_lidar.random(n) < c.dropout_prob
        noise = self._rng_lidar.normal(0.0, c.range_noise_m, n)
        keep = hit & ~drop
        rng_m = dist[keep] + noise[keep]
        pts = (self._lidar_dirs[keep] * rng_m[:, None]).astype(np.float32)
        self.last_scan_labels = labels[keep]
        self.stats.scans += 1
        self.stats.lidar_returns += int(keep.sum())
        self.stats.lidar_dropouts += int((hit & drop).sum())
        stamp = float(d.time) - self.model.opt.timestep
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[b.lidar_site])
        position = (float(origin[0]), float(origin[1]), float(origin[2]))
        orientation = (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3]))
        return PointCloud(pts, "lidar", stamp), Pose(position, orientation, stamp)

    def _check_end(
        self, x: float, y: float, up_z: float, cmd: tuple[float, float], dt: float
    ) -> str | None:
        cfg = self.config
        if up_z < math.cos(math.radians(cfg.max_tilt_deg)):
            return "flipped"
        if not self.terrain.inside(x, y, cfg.world_margin_m):
            return "left_world"
        if math.hypot(x - self.goal[0], y - self.goal[1]) <= cfg.goal_radius_m:
            return "goal"
        b = self._built
        vel = self.data.qvel[b.base_qvel : b.base_qvel + 6]
        moving = math.hypot(vel[0], vel[1]) >= cfg.stuck_speed_mps or abs(vel[5]) >= 0.05
        commanded = abs(cmd[0]) > 0.1 or abs(cmd[1]) > 0.2
        self._stuck_s = self._stuck_s + dt if (commanded and not moving) else 0.0
        if self._stuck_s >= cfg.stuck_time_s:
            return "stuck"
        if cfg.max_time_s > 0 and self.data.time >= cfg.max_time_s:
            return "timeout"
        return None

    def step(self, command: tuple[float, float]) -> StepResult:
        """Hold `command` = (v_mps, omega_radps) for one control period and return the outputs.

        Commands beyond the robot's limits are clipped (counted in `stats.clipped_commands`).
        Raises SimulationError when called after the episode ended (call `reset()`).
        """
        if self._done is not None:
            raise SimulationError(f"the episode ended ({self._done}); call reset() first")
        cmd = self._clip_command(command)
        cfg, r = self.config, self.robot
        m, d, b = self.model, self.data, self._built
        half = 0.5 * cmd[1] * r.skid_factor * r.track_m
        left = (cmd[0] - half) / r.wheel_radius_m
        right = (cmd[0] + half) / r.wheel_radius_m
        fl, fr, rl, rr = b.wheel_actuators
        d.ctrl[fl] = d.ctrl[rl] = left
        d.ctrl[fr] = d.ctrl[rr] = right

        n_imu, n_sub = cfg.imu_per_control, cfg.steps_per_imu
        dt_imu = 1.0 / cfg.imu.rate_hz
        stamps = np.empty(n_imu)
        acc = np.empty((n_imu, 3))
        gyr = np.empty((n_imu, 3))
        aa, ga = b.accel_adr, b.gyro_adr
        scan: PointCloud | None = None
        odom_poses: list[Pose] = []
        per_odom = cfg.imu_per_odom
        scan_period = 1.0 / cfg.lidar.rate_hz
        lidar_on = cfg.lidar.enabled
        veg_on = cfg.vegetation_forces and self._has_veg
        reason: str | None = None
        pose = self._last_pose
        last: tuple[np.ndarray, np.ndarray, float] | None = None
        k = 0
        while k < n_imu:
            if veg_on:
                self._vegetation_force()
            sa = np.zeros(3)
            sg = np.zeros(3)
            for _ in range(n_sub):
                self._tyre_forces()
                mujoco.mj_step(m, d)
                sa += d.sensordata[aa : aa + 3]
                sg += d.sensordata[ga : ga + 3]
            self.stats.physics_steps += n_sub
            if (
                not (np.isfinite(d.qpos).all() and np.isfinite(sa).all())
                or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
            ):
                reason = "unstable"
                break
            stamps[k] = d.time - m.opt.timestep
            acc[k] = sa / n_sub
            gyr[k] = sg / n_sub
            k += 1
            xp, xq = d.xpos[b.base_body], d.xquat[b.base_body]
            qw, qx, qy, qz = float(xq[0]), float(xq[1]), float(xq[2]), float(xq[3])
            yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            up_z = 1 - 2 * (qx * qx + qy * qy)  # world z of the body's z axis
            self._integrate_odom(yaw, dt_imu)
            last = (xp.copy(), xq.copy(), float(stamps[k - 1]))
            scan_due = lidar_on and d.time - m.opt.timestep >= self._next_scan_s - 1e-9
            if scan_due or self._imu_count % per_odom == 0:
                true_now = Pose(
                    (float(xp[0]), float(xp[1]), float(xp[2])), (qw, qx, qy, qz), last[2]
                )
                self._last_odom = self._odom_pose(true_now)
                self._last_odom_true = true_now
                odom_poses.append(self._last_odom)
            self._imu_count += 1
            if scan_due:
                scan, self.last_lidar_pose = self._scan()
                self._next_scan_s += scan_period
            reason = self._check_end(float(xp[0]), float(xp[1]), up_z, cmd, dt_imu)
            if reason is not None:
                break
        if last is not None:
            p, q, stamp = last
            pose = Pose(
                (float(p[0]), float(p[1]), float(p[2])),
                (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                stamp,
            )
        imu = self._imu_batch(stamps[:k], acc[:k], gyr[:k])
        self._last_pose = pose
        self.stats.control_steps += 1
        self.stats.imu_samples += k
        self.stats.sim_time_s = float(d.time)
        if reason == "unstable":
            d.ctrl[:] = 0.0
        self._done = reason
        return StepResult(
            imu=imu,
            scan=scan,
            odom_poses=tuple(odom_poses),
            odom=self._last_odom,
            true_pose=pose,
            time_s=pose.stamp_s,
            done=reason is not None,
            reason=reason,
        )

    def _imu_batch(self, stamps: np.ndarray, acc: np.ndarray, gyr: np.ndarray) -> ImuBatch:
        n = len(stamps)
        ic = self.config.imu
        rng = self._rng_imu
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

    def _integrate_odom(self, yaw: float, dt: float) -> None:
        """Dead-reckon the planar odometry one IMU period (true yaw `yaw`) with the drift."""
        oc = self.config.odom
        rng = self._rng_odom
        b = self._built
        dyaw = math.remainder(yaw - self._prev_true_yaw, 2 * math.pi)
        self._prev_true_yaw = yaw
        vx, vy = float(self.data.qvel[b.base_qvel]), float(self.data.qvel[b.base_qvel + 1])
        c, s = math.cos(yaw), math.sin(yaw)
        noise_v, noise_w = rng.normal(0.0, 1.0, 2)
        fwd = (c * vx + s * vy) * (1 + oc.scale_error) + oc.speed_noise_std * noise_v
        lat = (-s * vx + c * vy) * (1 + oc.scale_error)
        self._odom_yaw += dyaw + (oc.yaw_rate_bias_radps + oc.yaw_rate_noise_std * noise_w) * dt
        co, so = math.cos(self._odom_yaw), math.sin(self._odom_yaw)
        self._odom_xy += dt * np.array([co * fwd - so * lat, so * fwd + co * lat])
