"""The `World` protocol: what a study needs of a simulated world (numpy and stdlib only).

`arte.sim.SimWorld` satisfies it; the experiments take a `World`, never the simulator's class,
so that they read nothing private and another simulator (or a replayed log with its truth) can
stand in. What a robot has (`StepOutput.imu`, `.scan`, `.odom_poses`, `.odom`, and
`World.lidar_extrinsic`) may feed ARTE; everything else is truth, for scoring only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

from arte.core.robot import RobotGeometry
from arte.core.types import ImuBatch, PointCloud, Pose

XY = tuple[float, float]


@runtime_checkable
class StepOutput(Protocol):
    """What one control period produced (`arte.sim.StepResult` is one)."""

    @property
    def imu(self) -> ImuBatch:
        """Every IMU sample of the period (body frame; specific force incl. gravity)."""

    @property
    def scan(self) -> PointCloud | None:
        """The LiDAR scan of the period (points in the "lidar" frame), or None."""

    @property
    def odom_poses(self) -> Sequence[Pose]:
        """The odometry messages of the period (odom frame), oldest first; may be empty."""

    @property
    def odom(self) -> Pose:
        """The latest odometry pose so far (odom frame)."""

    @property
    def true_pose(self) -> Pose:
        """Ground-truth base pose (world frame) at the end of the period: scores only."""

    @property
    def time_s(self) -> float:
        """Simulated time at the end of the period."""

    @property
    def done(self) -> bool:
        """The episode has ended; `reason` says why."""

    @property
    def reason(self) -> str | None:
        """Why the episode ended ("goal", "left_world", "flipped", "stuck", "timeout",
        "unstable"), or None."""


@runtime_checkable
class TerrainTruth(Protocol):
    """What a study reads of the true terrain."""

    @property
    def half_extent_m(self) -> XY:
        """(W/2, H/2): the terrain spans [-W/2, W/2] x [-H/2, H/2] in the world frame."""

    def inside(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """Whether world (x, y) lies at least `margin_m` inside the terrain's edge."""


@runtime_checkable
class RobotModel(Protocol):
    """The simulated robot as the rest of ARTE sees it."""

    def geometry(self) -> RobotGeometry:
        """Wheel layout, body box, LiDAR mount and limits."""


@runtime_checkable
class World(Protocol):
    """A robot in a world, driven one control period at a time.

    Frames: the world frame (truth), the odom frame (what the robot's odometry reports; its
    origin is the episode's start) and the LiDAR frame (`lidar_extrinsic` from the base).
    """

    @property
    def robot(self) -> RobotModel:
        """The robot (its `geometry()` is what mapping, supervision and planning need)."""

    @property
    def terrain(self) -> TerrainTruth:
        """The true terrain: scores only."""

    @property
    def goal(self) -> XY:
        """The mission's goal (world frame): what an operator gives the robot."""

    @property
    def routes(self) -> Mapping[str, Sequence[XY]]:
        """Named reference routes (world-frame polylines)."""

    @property
    def pose(self) -> Pose:
        """Ground-truth base pose (world frame) of the latest outputs: scores and drivers only."""

    @property
    def lidar_extrinsic(self) -> Pose:
        """Pose of the LiDAR in the base frame (base_link -> lidar)."""

    @property
    def odom_origin(self) -> Pose:
        """World pose of the odom frame's origin (truth)."""

    @property
    def time_s(self) -> float:
        """Simulated time of the latest outputs."""

    def odom_to_world(self) -> Pose:
        """The transform world_T_odom now (truth, drift included): scores only."""

    def step(self, command: tuple[float, float]) -> StepOutput:
        """Hold `command` = (v_mps, omega_radps) for one control period."""

    def reset(self, start: tuple[float, float, float] | None = None) -> Pose:
        """Start a new episode at `start` (x, y, yaw_rad; default the world's start)."""
