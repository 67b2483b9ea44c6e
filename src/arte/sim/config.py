"""Configuration of the simulated robot, its sensors and the episode (frozen dataclasses).

Every default is documented here and in docs/sim.md. Override with `dataclasses.replace` or
through `make_world(..., **overrides)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from arte.core.errors import ConfigError
from arte.core.limits import (
    MAX_DURATION_S,
    MAX_RATE_HZ,
    MAX_ROBOT_M,
    MAX_SPEED_MPS,
    check_int,
    check_number,
    check_vector,
)
from arte.core.robot import RobotGeometry

# Upper bounds of SimRobot's fields (docs/settings.md): a ground robot, not a typo.
_ROBOT_MAX = {
    "chassis_mass_kg": 10_000.0,
    "wheel_mass_kg": 1_000.0,
    "length_m": MAX_ROBOT_M,
    "width_m": MAX_ROBOT_M,
    "chassis_height_m": MAX_ROBOT_M,
    "ground_clearance_m": MAX_ROBOT_M,
    "wheel_radius_m": MAX_ROBOT_M,
    "track_m": MAX_ROBOT_M,
    "wheelbase_m": MAX_ROBOT_M,
    "max_speed_mps": MAX_SPEED_MPS,
    "max_yaw_rate_radps": 100.0,
    "wheel_gain": 1e6,
    "wheel_torque_limit_nm": 1e6,
    "skid_factor": 100.0,
    "wheel_armature_kgm2": 1e4,
    "lateral_friction_ratio": 100.0,
    "slip_speed_mps": MAX_SPEED_MPS,
}


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class SimRobot:
    """A Husky-like skid-steer robot: what the physics needs of it (`geometry()` gives the part
    the rest of ARTE reads, as an `arte.core.RobotGeometry`).

    The base frame sits at the midpoint between the four wheel axles (x forward, y left, z up);
    at rest on flat ground its origin is `wheel_radius_m` above the ground.

    Attributes:
        chassis_mass_kg: mass of the chassis box (the wheels add `4 * wheel_mass_kg`).
        wheel_mass_kg: mass of one wheel.
        length_m, width_m: chassis footprint (Husky: 0.99 x 0.67 m).
        chassis_height_m: height of the chassis box.
        ground_clearance_m: gap between the ground and the chassis bottom at rest.
        wheel_radius_m: wheel radius (Husky: 0.165 m); wheels are spheres for the contact.
        track_m: lateral distance between left and right wheel centres (Husky: 0.555 m).
        wheelbase_m: longitudinal distance between front and rear axles (Husky: 0.512 m).
        lidar_mount_m: LiDAR position in the base frame (axes aligned with the base).
        imu_mount_m: IMU position in the base frame (axes aligned with the base).
        max_speed_mps: |v| limit; larger commands are clipped and counted.
        max_yaw_rate_radps: |omega| limit; larger commands are clipped and counted.
        wheel_gain: velocity-servo gain kv of each wheel motor (N m s/rad).
        wheel_torque_limit_nm: motor torque limit of each wheel.
        skid_factor: skid-steer correction: wheel speeds for a yaw rate omega are computed with an
            effective track `skid_factor * track_m`, which compensates the lateral slip of the
            wheels so that the measured yaw rate follows the command on firm ground.
        wheel_armature_kgm2: reflected inertia of each geared wheel motor.
        lateral_friction_ratio: the tyre's lateral friction coefficient as a fraction of the
            ground's (longitudinal) one; lugged tyres grip less sideways, which is what lets a
            skid-steer robot turn.
        slip_speed_mps: slip speed over which the tyre force rises to its Coulomb limit
            (regularised friction: F = -mu N s / sqrt(s^2 + slip_speed^2) per axis).
    """

    chassis_mass_kg: float = 40.0
    wheel_mass_kg: float = 2.5
    length_m: float = 0.99
    width_m: float = 0.67
    chassis_height_m: float = 0.25
    ground_clearance_m: float = 0.13
    wheel_radius_m: float = 0.165
    track_m: float = 0.555
    wheelbase_m: float = 0.512
    lidar_mount_m: tuple[float, float, float] = (0.1, 0.0, 0.55)
    imu_mount_m: tuple[float, float, float] = (0.0, 0.0, 0.05)
    max_speed_mps: float = 1.0
    max_yaw_rate_radps: float = 2.0
    wheel_gain: float = 30.0
    wheel_torque_limit_nm: float = 45.0
    skid_factor: float = 1.3
    wheel_armature_kgm2: float = 0.3
    lateral_friction_ratio: float = 0.6
    slip_speed_mps: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "chassis_mass_kg",
            "wheel_mass_kg",
            "length_m",
            "width_m",
            "chassis_height_m",
            "wheel_radius_m",
            "track_m",
            "wheelbase_m",
            "max_speed_mps",
            "max_yaw_rate_radps",
            "wheel_gain",
            "wheel_torque_limit_nm",
            "skid_factor",
            "wheel_armature_kgm2",
            "lateral_friction_ratio",
            "slip_speed_mps",
        ):
            _positive(f"SimRobot.{name}", float(getattr(self, name)))
        _non_negative("SimRobot.ground_clearance_m", self.ground_clearance_m)
        for name, hi in _ROBOT_MAX.items():
            check_number("SimRobot", name, getattr(self, name), lo=0, hi=hi)
        check_vector("SimRobot", "lidar_mount_m", self.lidar_mount_m, 3, MAX_ROBOT_M)
        check_vector("SimRobot", "imu_mount_m", self.imu_mount_m, 3, MAX_ROBOT_M)

    @property
    def mass_kg(self) -> float:
        """Total mass of chassis and wheels."""
        return self.chassis_mass_kg + 4 * self.wheel_mass_kg

    def geometry(self) -> RobotGeometry:
        """The robot as the rest of ARTE sees it: wheel layout, body box, LiDAR mount, limits."""
        return RobotGeometry(
            length_m=self.length_m,
            width_m=self.width_m,
            height_m=self.chassis_height_m + self.ground_clearance_m,
            wheelbase_m=self.wheelbase_m,
            track_m=self.track_m,
            wheel_radius_m=self.wheel_radius_m,
            max_speed_mps=self.max_speed_mps,
            max_yaw_rate_radps=self.max_yaw_rate_radps,
            lidar_xyz_m=self.lidar_mount_m,
            base_height_m=self.wheel_radius_m,
        )


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """A spinning multi-beam LiDAR (default: 16 beams x 1024 azimuths, +-15 deg, 10 Hz, 30 m).

    All rays of one scan are cast at the same instant (no motion distortion). Vegetation returns
    only within `vegetation_range_m` (a cost cut; a local map rarely reaches further); ground and
    rocks to `max_range_m`. Both casters intersect the same ray-only geometry (the MuJoCo meshes
    of geom groups 3 and 4, which exclude the robot and the collision heightfields):
    "mujoco" casts with `mj_multiRay` (its ray-mesh test has no early exit: about 25 ms per
    16 x 1024 scan here); "numba" walks the same triangles and tufts cell by cell along each ray
    and stops at the first hit (tests check it against mj_multiRay). Range noise is
    Gaussian along the ray; a dropout removes a return; rays with no surface within
    `max_range_m` return nothing.
    """

    beams: int = 16
    azimuths: int = 1024
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    rate_hz: float = 10.0
    max_range_m: float = 30.0
    vegetation_range_m: float = 15.0
    min_range_m: float = 0.3
    range_noise_m: float = 0.02
    dropout_prob: float = 0.01
    enabled: bool = True
    caster: str = "numba"

    def __post_init__(self) -> None:
        if self.beams < 1 or self.azimuths < 1:
            raise ConfigError(
                f"LidarConfig needs beams, azimuths >= 1, got {self.beams}, {self.azimuths}"
            )
        if self.max_elevation_deg < self.min_elevation_deg:
            raise ConfigError(
                f"LidarConfig.max_elevation_deg ({self.max_elevation_deg}) < min_elevation_deg "
                f"({self.min_elevation_deg})"
            )
        _positive("LidarConfig.rate_hz", self.rate_hz)
        _positive("LidarConfig.max_range_m", self.max_range_m)
        _positive("LidarConfig.vegetation_range_m", self.vegetation_range_m)
        _non_negative("LidarConfig.min_range_m", self.min_range_m)
        _non_negative("LidarConfig.range_noise_m", self.range_noise_m)
        if self.caster not in ("numba", "mujoco"):
            raise ConfigError(
                f"LidarConfig.caster must be 'numba' or 'mujoco', got {self.caster!r}"
            )
        if not 0.0 <= self.dropout_prob < 1.0:
            raise ConfigError(
                f"LidarConfig.dropout_prob must be in [0, 1), got {self.dropout_prob}"
            )
        # Limits (docs/settings.md): at most 1024 beams, 65,536 azimuths and 2**22 rays a
        # scan (the caster's buffers), elevations within ±90 deg, rate at most 1 kHz, ranges
        # at most 1 km (min below max), noise at most 10 m
        check_int("LidarConfig", "beams", self.beams, 1, 1024)
        check_int("LidarConfig", "azimuths", self.azimuths, 1, 65_536)
        if self.beams * self.azimuths > 2**22:
            raise ConfigError(
                f"LidarConfig.beams={self.beams} x azimuths={self.azimuths} = "
                f"{self.beams * self.azimuths} rays a scan, at most {2**22}"
            )
        for name in ("min_elevation_deg", "max_elevation_deg"):
            check_number("LidarConfig", name, getattr(self, name), lo=-90.0, hi=90.0)
        check_number("LidarConfig", "rate_hz", self.rate_hz, lo=0, lo_open=True, hi=1000.0)
        for name in ("max_range_m", "vegetation_range_m", "min_range_m"):
            check_number("LidarConfig", name, getattr(self, name), lo=0, hi=1000.0)
        check_number("LidarConfig", "range_noise_m", self.range_noise_m, lo=0, hi=10.0)
        if self.min_range_m >= self.max_range_m:
            raise ConfigError(
                f"LidarConfig.min_range_m={self.min_range_m} must be below max_range_m="
                f"{self.max_range_m}"
            )


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """A body-mounted IMU sampled at `rate_hz`.

    Each sample is the mean of MuJoCo's accelerometer / gyro over the physics steps of its
    sample period (the decimation filter of a real IMU), plus noise and bias added here
    (MuJoCo's sensor `noise` attribute is not applied). Biases start at a random value
    (std `*_bias_std`) and walk (std `*_bias_walk` per sqrt(second)).
    """

    rate_hz: float = 200.0
    accel_noise_std: float = 0.05
    gyro_noise_std: float = 0.004
    accel_bias_std: float = 0.03
    gyro_bias_std: float = 0.002
    accel_bias_walk: float = 0.002
    gyro_bias_walk: float = 0.0002

    def __post_init__(self) -> None:
        _positive("ImuConfig.rate_hz", self.rate_hz)
        for name in (
            "accel_noise_std",
            "gyro_noise_std",
            "accel_bias_std",
            "gyro_bias_std",
            "accel_bias_walk",
            "gyro_bias_walk",
        ):
            _non_negative(f"ImuConfig.{name}", float(getattr(self, name)))
            check_number("ImuConfig", name, getattr(self, name), lo=0, hi=1e3)
        check_number("ImuConfig", "rate_hz", self.rate_hz, lo=0, lo_open=True, hi=MAX_RATE_HZ)


@dataclass(frozen=True, slots=True)
class OdomConfig:
    """Planar odometry with drift, published at `rate_hz` in its own "odom" frame.

    The odometry integrates the true body-frame forward speed times `(1 + scale_error)` and the
    true yaw rate plus `yaw_rate_bias_radps` (plus white noise of the given std per IMU period);
    its z, roll and pitch are copied from the ground truth (as an IMU-aided estimator gives
    them). The odom frame is where the robot started: the odometry reads (0, 0, yaw 0) at the
    start of an episode, as on a robot; `SimWorld.odom_to_world()` gives the transform (truth,
    for scoring only).

    The default is LiDAR-inertial grade (FAST-LIO-class estimators drift of the order of 0.1 %
    of the distance travelled on their published sequences): scale 0.2 %, yaw-rate bias
    3e-5 rad/s; over the demo's 160 m tour the drift stays near 0.3 m (tested: < 1 % of the
    distance). `OdomConfig.wheel()` gives wheel odometry (scale 1 %, yaw-rate bias 1e-3 rad/s).
    All zeros: odometry equals the ground-truth pose (in the odom frame).
    """

    scale_error: float = 0.002
    yaw_rate_bias_radps: float = 3e-5
    speed_noise_std: float = 0.005
    yaw_rate_noise_std: float = 0.001
    rate_hz: float = 50.0

    @classmethod
    def wheel(cls) -> OdomConfig:
        """Wheel odometry of a skid-steer robot: 1 % scale error, 1e-3 rad/s yaw-rate bias."""
        return cls(0.01, 0.001, 0.01, 0.002)

    @classmethod
    def exact(cls) -> OdomConfig:
        """Odometry equal to the ground truth (for tests and the probe)."""
        return cls(0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("scale_error", "yaw_rate_bias_radps"):
            if not math.isfinite(float(getattr(self, name))):
                raise ConfigError(f"OdomConfig.{name} must be finite")
        _positive("OdomConfig.rate_hz", self.rate_hz)
        _non_negative("OdomConfig.speed_noise_std", self.speed_noise_std)
        _non_negative("OdomConfig.yaw_rate_noise_std", self.yaw_rate_noise_std)
        # Limits (docs/settings.md): |scale_error| < 1, |bias| and noise at most 100
        check_number("OdomConfig", "scale_error", self.scale_error, lo=-0.999, hi=0.999)
        check_number("OdomConfig", "yaw_rate_bias_radps", self.yaw_rate_bias_radps, lo=-100.0,
                     hi=100.0)  # fmt: skip
        check_number("OdomConfig", "speed_noise_std", self.speed_noise_std, lo=0, hi=100.0)
        check_number("OdomConfig", "yaw_rate_noise_std", self.yaw_rate_noise_std, lo=0, hi=100.0)
        check_number("OdomConfig", "rate_hz", self.rate_hz, lo=0, lo_open=True, hi=MAX_RATE_HZ)


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything about a simulated episode that is not the terrain.

    Attributes:
        timestep_s: physics step (2.5 ms; two steps per IMU sample at 200 Hz).
        control_period_s: how long one `step(command)` holds the command.
        robot, lidar, imu, odom: the robot and its sensors.
        goal_radius_m: the episode ends with reason "goal" within this distance of the goal.
        world_margin_m: "left_world" when the base comes this close to the terrain's edge.
        max_tilt_deg: "flipped" when roll or pitch makes the body's z axis tilt beyond this.
        stuck_time_s: "stuck" when a non-zero command has moved the robot less than
            `stuck_speed_mps` (and turned it less than 0.05 rad/s) for this long.
        max_time_s: "timeout" after this much simulated time (0: no limit).
        vegetation_forces: apply the vegetation drag and vibration model.
    """

    timestep_s: float = 0.0025
    control_period_s: float = 0.05
    robot: SimRobot = field(default_factory=SimRobot)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    odom: OdomConfig = field(default_factory=OdomConfig)
    goal_radius_m: float = 1.0
    world_margin_m: float = 1.0
    max_tilt_deg: float = 60.0
    stuck_time_s: float = 4.0
    stuck_speed_mps: float = 0.05
    max_time_s: float = 0.0
    vegetation_forces: bool = True

    def __post_init__(self) -> None:
        _positive("SimConfig.timestep_s", self.timestep_s)
        _positive("SimConfig.control_period_s", self.control_period_s)
        _positive("SimConfig.goal_radius_m", self.goal_radius_m)
        _non_negative("SimConfig.world_margin_m", self.world_margin_m)
        _positive("SimConfig.stuck_time_s", self.stuck_time_s)
        _non_negative("SimConfig.max_time_s", self.max_time_s)
        if not 0 < self.max_tilt_deg < 180:
            raise ConfigError(
                f"SimConfig.max_tilt_deg must be in (0, 180), got {self.max_tilt_deg}"
            )
        # Limits (docs/settings.md): timestep at most 0.1 s, periods and times at most a day,
        # the goal radius and world margin at most 1 km, stuck speed at most 100 m/s
        check_number("SimConfig", "timestep_s", self.timestep_s, lo=0, lo_open=True, hi=0.1)
        for name in ("control_period_s", "stuck_time_s"):
            check_number("SimConfig", name, getattr(self, name), lo=0, lo_open=True,
                         hi=MAX_DURATION_S)  # fmt: skip
        check_number("SimConfig", "max_time_s", self.max_time_s, lo=0, hi=MAX_DURATION_S * 365)
        for name in ("goal_radius_m", "world_margin_m"):
            check_number("SimConfig", name, getattr(self, name), lo=0, hi=1000.0)
        check_number("SimConfig", "stuck_speed_mps", self.stuck_speed_mps, lo=0, hi=MAX_SPEED_MPS)
        imu_period = 1.0 / self.imu.rate_hz
        ratio = imu_period / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"the IMU period ({imu_period} s) must be a whole multiple of timestep_s "
                f"({self.timestep_s} s)"
            )
        ratio = self.control_period_s / imu_period
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"control_period_s ({self.control_period_s} s) must be a whole multiple of the "
                f"IMU period ({imu_period} s)"
            )
        if self.lidar.enabled and self.control_period_s > 1.0 / self.lidar.rate_hz + 1e-9:
            raise ConfigError(
                f"control_period_s ({self.control_period_s} s) must not exceed the LiDAR period "
                f"({1.0 / self.lidar.rate_hz} s): one step returns at most one scan"
            )
        ratio = self.imu.rate_hz / self.odom.rate_hz
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"the odometry rate ({self.odom.rate_hz} Hz) must divide the IMU rate "
                f"({self.imu.rate_hz} Hz)"
            )

    @property
    def steps_per_imu(self) -> int:
        """Physics steps per IMU sample."""
        return round(1.0 / self.imu.rate_hz / self.timestep_s)

    @property
    def imu_per_odom(self) -> int:
        """IMU samples per odometry message."""
        return round(self.imu.rate_hz / self.odom.rate_hz)

    @property
    def imu_per_control(self) -> int:
        """IMU samples per control period."""
        return round(self.control_period_s * self.imu.rate_hz)
