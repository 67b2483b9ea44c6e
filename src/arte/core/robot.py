"""Geometry of the robot that the mapping, supervision and planning layers need."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arte.core.errors import ConfigError
from arte.core.limits import MAX_ROBOT_M, MAX_SPEED_MPS, check_number, check_vector
from arte.core.types import F64, Pose


@dataclass(frozen=True, slots=True)
class RobotGeometry:
    """A four-wheeled skid-steer robot (defaults: Clearpath Husky A200).

    Attributes:
        length_m: body length along x, metres.
        width_m: body width along y, metres.
        height_m: body height above the ground, metres.
        wheelbase_m: distance between front and rear axles, metres.
        track_m: distance between left and right wheel centres, metres.
        wheel_radius_m: wheel radius, metres.
        max_speed_mps: top forward speed, m/s.
        max_yaw_rate_radps: top turn rate, rad/s.
        lidar_xyz_m: LiDAR position in the body frame (x forward, y left, z up), metres.
        base_height_m: height of the body frame origin above the ground when level, metres.

    Limits (docs/settings.md): lengths in (0, 20 m] (`base_height_m` in [0, 20 m]), the
    LiDAR's coordinates finite within ±20 m, speed in (0, 100 m/s], yaw rate in (0, 100 rad/s].
    """

    length_m: float = 0.99
    width_m: float = 0.67
    height_m: float = 0.39
    wheelbase_m: float = 0.512
    track_m: float = 0.555
    wheel_radius_m: float = 0.165
    max_speed_mps: float = 1.0
    max_yaw_rate_radps: float = 2.0
    lidar_xyz_m: tuple[float, float, float] = (0.1, 0.0, 0.45)
    base_height_m: float = 0.165

    def __post_init__(self) -> None:
        for name in (
            "length_m",
            "width_m",
            "wheelbase_m",
            "track_m",
            "wheel_radius_m",
            "max_speed_mps",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"RobotGeometry.{name} must be > 0, got {v!r}")
        owner = "RobotGeometry"
        for name in ("length_m", "width_m", "height_m", "wheelbase_m", "track_m", "wheel_radius_m"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=MAX_ROBOT_M)
        check_number(owner, "base_height_m", self.base_height_m, lo=0, hi=MAX_ROBOT_M)
        check_number(owner, "max_speed_mps", self.max_speed_mps, lo=0, lo_open=True,
                     hi=MAX_SPEED_MPS)  # fmt: skip
        check_number(owner, "max_yaw_rate_radps", self.max_yaw_rate_radps, lo=0, lo_open=True,
                     hi=100.0)  # fmt: skip
        check_vector(owner, "lidar_xyz_m", self.lidar_xyz_m, 3, MAX_ROBOT_M)

    @property
    def lidar_extrinsic(self) -> Pose:
        """The base -> LiDAR pose (axes aligned with the body, at `lidar_xyz_m`)."""
        return Pose(self.lidar_xyz_m)

    def wheel_offsets(self) -> F64:
        """(4, 2) wheel contact points in the body frame: front-left, front-right, rear-left,
        rear-right."""
        a, b = self.wheelbase_m / 2, self.track_m / 2
        return np.array([[a, b], [a, -b], [-a, b], [-a, -b]], dtype=np.float64)

    def wheel_positions(self, pose: Pose) -> F64:
        """(4, 2) world (x, y) of the wheel contacts at `pose` (order of `wheel_offsets`)."""
        yaw = pose.yaw_rad
        c, s = math.cos(yaw), math.sin(yaw)
        off = self.wheel_offsets()
        x = pose.position[0] + c * off[:, 0] - s * off[:, 1]
        y = pose.position[1] + s * off[:, 0] + c * off[:, 1]
        return np.stack([x, y], axis=1)

    def body_box_mask(self, points_body: np.ndarray, margin_m: float = 0.1) -> np.ndarray:
        """(N,) bool: points (body frame) inside the robot's bounding box grown by `margin_m`.

        Such points are returns from the robot itself; they must never enter the map.
        """
        p = np.asarray(points_body)
        hx = self.length_m / 2 + margin_m
        hy = self.width_m / 2 + margin_m
        z_lo = -self.base_height_m - margin_m
        z_hi = self.height_m + self.lidar_xyz_m[2] + margin_m
        return (
            (np.abs(p[:, 0]) <= hx)
            & (np.abs(p[:, 1]) <= hy)
            & (p[:, 2] >= z_lo)
            & (p[:, 2] <= z_hi)
        )
