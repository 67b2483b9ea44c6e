"""Physics: the MuJoCo model and data of one robot on one terrain, the drive, the tyre and
vegetation forces, and the true state.

Nothing here adds sensor noise or decides when an episode ends: the sensors (`sensors.py`) read
this state, the tasks (`tasks.py`) judge it, and `SimWorld` (`world.py`) composes them.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from arte.core.errors import ConfigError
from arte.core.types import Pose, quat_from_rpy
from arte.sim._tyre import tyre_wrench, vegetation_engagement
from arte.sim.config import SimConfig, SimRobot
from arte.sim.model import BuiltModel, build_model
from arte.sim.terrain import Terrain

VEGETATION_STREAM = 104
"""Random stream of the stem-impact force (the sensors' streams are in sensors.py, the
terrain's in terrain.py)."""

_OU_TIME_S = 0.02  # correlation time of the stem-impact force
_VIB_AXIS_WEIGHT = np.array([0.6, 0.6, 1.0])  # stems push more up/down than sideways


def stream_rng(seed: int, stream: int) -> np.random.Generator:
    """The random generator of stream `stream` of the world seeded `seed` (independent streams:
    what one draws never shifts another)."""
    return np.random.default_rng([seed, stream])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (N, 3) arrays (np.cross is slow on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def pose_on_ground(terrain: Terrain, robot: SimRobot, x: float, y: float, yaw: float) -> Pose:
    """The base pose that drops the robot onto the ground at (x, y) heading `yaw` (3 cm above
    its resting height)."""
    z = float(terrain.height_at(x, y)) + robot.wheel_radius_m + 0.03
    return Pose((x, y, z), quat_from_rpy(0.0, 0.0, yaw))


class Physics:
    """The MuJoCo model and data of one robot on one terrain.

    Attributes:
        terrain: the generated terrain.
        config: the episode's settings (timestep, robot, vegetation forces).
        robot: `config.robot`.
        built: the compiled model and its ids (shared between copies of a world).
        model, data: MuJoCo's model and data.
    """

    def __init__(
        self,
        terrain: Terrain,
        config: SimConfig,
        start_pose: Pose,
        built: BuiltModel | None = None,
    ) -> None:
        self.terrain = terrain
        self.config = config
        self.robot = config.robot
        self.built = built or build_model(terrain, self.robot, config.timestep_s, start_pose)
        self.model: mujoco.MjModel = self.built.model
        if abs(self.model.opt.timestep - config.timestep_s) > 1e-12:
            raise ConfigError(
                f"the shared model steps {self.model.opt.timestep} s, the config {config.timestep_s} s"
            )
        self.data = mujoco.MjData(self.model)
        self._veg_tables()
        self._ou = np.zeros(3)
        self._rng_veg = stream_rng(0, VEGETATION_STREAM)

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
        b = self.built
        self._wheel_of = np.full(self.model.ngeom, -1, np.int64)
        for i, g in enumerate(b.wheel_geoms):
            self._wheel_of[g] = i
        self._mu_of = np.asarray(b.ground_friction, np.float64)
        self._wheel_body_arr = np.asarray(b.wheel_bodies, np.int64)
        self._root_of = np.asarray(self.model.body_rootid, np.int64)
        self._tyre_out = np.zeros((4, 6))

    # ----------------------------------------------------------------------------- episode

    def reset(self, pose: Pose, settle_s: float, rng_vegetation: np.random.Generator) -> None:
        """Put the base at `pose` and let it settle for `settle_s` (then time restarts at 0);
        the stem-impact force draws from `rng_vegetation` from now on."""
        m, d, b = self.model, self.data, self.built
        mujoco.mj_resetData(m, d)
        d.qpos[b.base_qpos : b.base_qpos + 3] = pose.position
        d.qpos[b.base_qpos + 3 : b.base_qpos + 7] = pose.orientation
        d.ctrl[:] = 0.0
        d.xfrc_applied[:] = 0.0
        for _ in range(round(settle_s / m.opt.timestep)):
            self.tyre_forces()
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self._rng_veg = rng_vegetation
        self._ou = np.zeros(3)

    # ------------------------------------------------------------------------------- state

    @property
    def time_s(self) -> float:
        """MuJoCo's time (the outputs of the last step describe the state one timestep earlier)."""
        return float(self.data.time)

    @property
    def has_vegetation(self) -> bool:
        """The terrain has vegetation (the vegetation forces can act)."""
        return self._has_veg

    @property
    def base_position(self) -> np.ndarray:
        """(3,) world position of the base (a view of MuJoCo's data)."""
        return self.data.xpos[self.built.base_body]

    @property
    def base_quaternion(self) -> np.ndarray:
        """(4,) world orientation (w, x, y, z) of the base (a view of MuJoCo's data)."""
        return self.data.xquat[self.built.base_body]

    @property
    def base_velocity(self) -> np.ndarray:
        """(6,) base velocity: linear (world frame), then angular (a view of MuJoCo's data)."""
        q = self.built.base_qvel
        return self.data.qvel[q : q + 6]

    def true_pose(self) -> Pose:
        """Ground-truth base pose, stamped with MuJoCo's time."""
        d, b = self.data, self.built
        return Pose(tuple(d.xpos[b.base_body]), tuple(d.xquat[b.base_body]), float(d.time))

    def unstable(self, accel_sum: np.ndarray) -> bool:
        """The state has blown up (non-finite, or MuJoCo's bad-acceleration warning)."""
        d = self.data
        return bool(
            not (np.isfinite(d.qpos).all() and np.isfinite(accel_sum).all())
            or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        )

    # ---------------------------------------------------------------------------- stepping

    def drive(self, command: tuple[float, float]) -> None:
        """Set the wheel servos for (v_mps, omega_radps) (already within the robot's limits)."""
        r, d, b = self.robot, self.data, self.built
        half = 0.5 * command[1] * r.skid_factor * r.track_m
        left = (command[0] - half) / r.wheel_radius_m
        right = (command[0] + half) / r.wheel_radius_m
        fl, fr, rl, rr = b.wheel_actuators
        d.ctrl[fl] = d.ctrl[rl] = left
        d.ctrl[fr] = d.ctrl[rr] = right

    def stop(self) -> None:
        """Zero the wheel servos' targets."""
        self.data.ctrl[:] = 0.0

    def advance(self, steps: int, vegetation: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """Step `steps` times (tyre forces before each; the vegetation force, when `vegetation`,
        once before all): returns the sums of the accelerometer's and the gyro's (3,) readings
        over the steps and whether the vegetation pushed the chassis."""
        m, d, b = self.model, self.data, self.built
        pushed = self.vegetation_force() if vegetation else False
        aa, ga = b.accel_adr, b.gyro_adr
        sa = np.zeros(3)
        sg = np.zeros(3)
        for _ in range(steps):
            self.tyre_forces()
            mujoco.mj_step(m, d)
            sa += d.sensordata[aa : aa + 3]
            sg += d.sensordata[ga : ga + 3]
        return sa, sg, pushed

    def vegetation_force(self) -> bool:
        """Drag and stem-impact vibration on the chassis while it is inside vegetation; whether
        it is (one IMU period of it)."""
        d, b, t = self.data, self.built, self.terrain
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
            return False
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
        return True

    def tyre_forces(self) -> None:
        """Tyre model: regularised Coulomb friction at each wheel contact, weaker sideways.

        Reads each wheel contact's normal force and the slip velocity of the wheel's material
        point there; writes the friction forces into the wheels' `xfrc_applied` (MuJoCo's own
        friction is off for these contacts, condim 1).
        """
        d, b = self.data, self.built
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
