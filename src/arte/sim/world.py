"""SimWorld: a Husky-like robot driving on a generated terrain, with IMU, LiDAR and odometry.

The composition of the parts (as dm_control splits an environment): the physics
(`physics.Physics`: MuJoCo, tyre and vegetation forces, the true state), the sensors
(`sensors.Lidar`, `sensors.Imu`, `sensors.Odometry`, each with its own random stream) and the
task (`tasks.GoToGoal`, `tasks.Roam`: when the episode ends). It satisfies `arte.core.World`.

Timing convention: MuJoCo evaluates sensors and body poses at the start of each physics step,
so after a step the outputs describe the state one timestep earlier; every output (IMU sample,
scan, pose) is stamped with that state's time. IMU samples are the mean of the physics steps in
their sample period (a real IMU's decimation filter).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt

from arte.core.errors import InputError, SimulationError
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.sim.config import SimConfig
from arte.sim.model import BuiltModel
from arte.sim.physics import VEGETATION_STREAM, Physics, pose_on_ground, stream_rng
from arte.sim.sensors import IMU_STREAM, LIDAR_STREAM, ODOM_STREAM, Imu, Lidar, Odometry
from arte.sim.tasks import GoToGoal, Task
from arte.sim.terrain import Terrain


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
        seed: the seed of every random stream (sensors, vegetation force).
        start: (x, y, yaw_rad) of the start; goal: (x, y) of the environment's goal.
        routes: named reference routes (polylines) of the environment, for studies and tests.
        robot: `config.robot`.
        task: when the episode ends (default `GoToGoal()`: at `goal`).
        physics: MuJoCo, the drive, the tyre and vegetation forces, the true state.
        lidar, imu, odometry: the sensors, each with its own random stream.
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
        task: Task | None = None,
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
        self.task: Task = task if task is not None else GoToGoal()
        start_pose = pose_on_ground(terrain, self.robot, *self.start)
        self.physics = Physics(terrain, self.config, start_pose, built)
        seed_ = self.seed
        self.lidar = Lidar(self.config.lidar, terrain, stream_rng(seed_, LIDAR_STREAM))
        self.imu = Imu(self.config.imu, stream_rng(seed_, IMU_STREAM))
        self.odometry = Odometry(self.config.odom, stream_rng(seed_, ODOM_STREAM), start_pose)
        self.stats = SimStats()
        self._done: str | None = None
        self.reset()

    # ----------------------------------------------------------------- construction helpers

    def fork(self, seed: int | None = None) -> SimWorld:
        """A copy of this world (same compiled model, fresh state and noise streams, a copy of
        the task)."""
        return SimWorld(
            self.terrain,
            self.start,
            self.goal,
            self.config,
            self.seed if seed is None else seed,
            self.name,
            self.routes,
            built=self.physics.built,
            task=copy.copy(self.task),
        )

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
        seed = self.seed
        self.physics.reset(
            pose_on_ground(self.terrain, self.robot, x, y, yaw),
            settle_s,
            stream_rng(seed, VEGETATION_STREAM),
        )
        self.imu.reset(stream_rng(seed, IMU_STREAM))
        self.lidar.reset(stream_rng(seed, LIDAR_STREAM))
        self.stats = SimStats()
        self._done = None
        self.task.reset()
        self._last_pose = self.physics.true_pose()
        self.odometry.reset(stream_rng(seed, ODOM_STREAM), self._last_pose)
        self._imu_count = 0
        return self._last_pose

    # ------------------------------------------------------------------------------- state

    @property
    def model(self) -> mujoco.MjModel:
        """MuJoCo's model (`physics.model`)."""
        return self.physics.model

    @property
    def data(self) -> mujoco.MjData:
        """MuJoCo's data (`physics.data`)."""
        return self.physics.data

    @property
    def built_model(self) -> BuiltModel:
        """The compiled model and its ids (shared by `fork` and the probe's copies)."""
        return self.physics.built

    @property
    def time_s(self) -> float:
        """Simulated time of the latest outputs."""
        return self.physics.time_s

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

    @property
    def odom(self) -> Pose:
        """The latest odometry pose (odom frame)."""
        return self.odometry.pose

    @property
    def odom_origin(self) -> Pose:
        """World pose of the odom frame's origin (where the episode started; planar)."""
        return self.odometry.origin

    @property
    def lidar_extrinsic(self) -> Pose:
        """Pose of the LiDAR in the base frame (base_link -> lidar in TF's terms)."""
        return Pose(tuple(self.robot.lidar_mount_m))  # type: ignore[arg-type]

    def odom_to_world(self) -> Pose:
        """The transform world_T_odom now (truth: it includes the odometry's drift so far).

        A point p in the odom frame lies at `odom_to_world().transform_points(p)` in the world.
        For scoring only; nothing of it may feed the loop.
        """
        return self.odometry.to_world()

    @property
    def last_lidar_pose(self) -> Pose | None:
        """Truth, for tests and scoring only: the LiDAR's world pose at the last scan."""
        return self.lidar.last_pose

    @property
    def last_scan_labels(self) -> npt.NDArray[np.int8]:
        """Truth, for tests and scoring only: which points of the last scan are vegetation."""
        return self.lidar.last_labels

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

    def step(self, command: tuple[float, float]) -> StepResult:
        """Hold `command` = (v_mps, omega_radps) for one control period and return the outputs.

        Commands beyond the robot's limits are clipped (counted in `stats.clipped_commands`).
        Raises SimulationError when called after the episode ended (call `reset()`).
        """
        if self._done is not None:
            raise SimulationError(f"the episode ended ({self._done}); call reset() first")
        cmd = self._clip_command(command)
        cfg, phys, stats = self.config, self.physics, self.stats
        lidar, odometry, task = self.lidar, self.odometry, self.task
        m, d = phys.model, phys.data
        phys.drive(cmd)

        n_imu, n_sub = cfg.imu_per_control, cfg.steps_per_imu
        dt_imu = 1.0 / cfg.imu.rate_hz
        stamps = np.empty(n_imu)
        acc = np.empty((n_imu, 3))
        gyr = np.empty((n_imu, 3))
        scan: PointCloud | None = None
        odom_poses: list[Pose] = []
        per_odom = cfg.imu_per_odom
        lidar_on = cfg.lidar.enabled
        veg_on = cfg.vegetation_forces and phys.has_vegetation
        reason: str | None = None
        pose = self._last_pose
        last: tuple[np.ndarray, np.ndarray, float] | None = None
        k = 0
        while k < n_imu:
            sa, sg, pushed = phys.advance(n_sub, veg_on)
            if pushed:
                stats.vegetation_time_s += dt_imu
            stats.physics_steps += n_sub
            if phys.unstable(sa):
                reason = "unstable"
                break
            stamps[k] = d.time - m.opt.timestep
            acc[k] = sa / n_sub
            gyr[k] = sg / n_sub
            k += 1
            xp, xq = phys.base_position, phys.base_quaternion
            qw, qx, qy, qz = float(xq[0]), float(xq[1]), float(xq[2]), float(xq[3])
            yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            up_z = 1 - 2 * (qx * qx + qy * qy)  # world z of the body's z axis
            vel = phys.base_velocity
            odometry.integrate(yaw, float(vel[0]), float(vel[1]), dt_imu)
            last = (xp.copy(), xq.copy(), float(stamps[k - 1]))
            scan_due = lidar_on and lidar.due(d.time - m.opt.timestep)
            if scan_due or self._imu_count % per_odom == 0:
                true_now = Pose(
                    (float(xp[0]), float(xp[1]), float(xp[2])), (qw, qx, qy, qz), last[2]
                )
                odom_poses.append(odometry.publish(true_now))
            self._imu_count += 1
            if scan_due:
                taken = lidar.scan(phys)
                lidar.advance()
                scan = taken.cloud
                stats.scans += 1
                stats.rays_cast += taken.rays_cast
                stats.lidar_returns += taken.returns
                stats.lidar_dropouts += taken.dropouts
            reason = task.check(phys, self.goal, float(xp[0]), float(xp[1]), up_z, cmd, dt_imu)
            if reason is not None:
                break
        if last is not None:
            p, q, stamp = last
            pose = Pose(
                (float(p[0]), float(p[1]), float(p[2])),
                (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                stamp,
            )
        imu = self.imu.measure(stamps[:k], acc[:k], gyr[:k])
        self._last_pose = pose
        stats.control_steps += 1
        stats.imu_samples += k
        stats.sim_time_s = float(d.time)
        if reason == "unstable":
            phys.stop()
        self._done = reason
        return StepResult(
            imu=imu,
            scan=scan,
            odom_poses=tuple(odom_poses),
            odom=odometry.pose,
            true_pose=pose,
            time_s=pose.stamp_s,
            done=reason is not None,
            reason=reason,
        )
