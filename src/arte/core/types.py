"""Core data types shared by every layer: poses, point clouds, IMU batches and grid geometry.

Conventions: world frame ENU (x east, y north, z up), body frame x forward, y left, z up.
Arrays are float32 for points and maps; timestamps are float64 seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from arte.core.errors import ConfigError, InputError

FloatArray = npt.NDArray[np.floating]
F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]


def _check_array(
    name: str, value: object, ndim: int, last: int | None, dtype: type | None
) -> np.ndarray:
    """Validate an array argument; raise InputError naming what was given."""
    if not isinstance(value, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(value).__name__}")
    if value.ndim != ndim or (last is not None and value.shape[-1] != last):
        want = f"(N, {last})" if ndim == 2 else f"{ndim}-d"
        raise InputError(f"{name} must have shape {want}, got {value.shape}")
    if dtype is not None and value.dtype != dtype:
        raise InputError(f"{name} must have dtype {np.dtype(dtype).name}, got {value.dtype}")
    return value


def quat_from_rpy(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of the intrinsic Z-Y-X rotation yaw, then pitch, then roll."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid pose of the body frame in the world frame at one instant.

    Attributes:
        position: (x, y, z) in metres, world frame.
        orientation: unit quaternion (w, x, y, z) rotating body vectors into the world frame.
        stamp_s: time in seconds.
    """

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    stamp_s: float = 0.0

    def __post_init__(self) -> None:
        if len(self.position) != 3 or len(self.orientation) != 4:
            raise InputError(
                f"Pose needs 3 position and 4 quaternion values, got {self.position!r}, "
                f"{self.orientation!r}"
            )
        values = (*self.position, *self.orientation, self.stamp_s)
        if not all(math.isfinite(float(v)) for v in values):
            raise InputError(f"Pose values must be finite, got {values!r}")
        norm = math.sqrt(sum(float(q) * float(q) for q in self.orientation))
        if norm < 1e-9:
            raise InputError(
                f"Pose orientation must be a non-zero quaternion, got {self.orientation!r}"
            )
        object.__setattr__(self, "position", tuple(float(p) for p in self.position))
        object.__setattr__(self, "orientation", tuple(float(q) / norm for q in self.orientation))
        object.__setattr__(self, "stamp_s", float(self.stamp_s))

    @classmethod
    def from_xyz_rpy(
        cls,
        x: float,
        y: float,
        z: float = 0.0,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        yaw_rad: float = 0.0,
        stamp_s: float = 0.0,
    ) -> Pose:
        """Build a pose from a position and roll, pitch, yaw (Z-Y-X) in radians."""
        return cls((x, y, z), quat_from_rpy(roll_rad, pitch_rad, yaw_rad), stamp_s)

    @property
    def rpy(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in radians, Z-Y-X convention."""
        w, x, y, z = self.orientation
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return roll, pitch, yaw

    @property
    def yaw_rad(self) -> float:
        """Heading in radians (counter-clockwise from the world x axis)."""
        return self.rpy[2]

    def rotation_matrix(self) -> F64:
        """(3, 3) rotation matrix body -> world."""
        w, x, y, z = self.orientation
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ],
            dtype=np.float64,
        )

    def compose(self, other: Pose) -> Pose:
        """`self` ∘ `other`: the pose of `other`'s frame when `other` is given in this pose's
        frame (odom_T_base.compose(base_T_lidar) = odom_T_lidar). Stamped with the later of
        the two stamps (a static transform carries 0, as in TF)."""
        rot = self.rotation_matrix()
        pos = rot @ np.asarray(other.position) + np.asarray(self.position)
        w1, x1, y1, z1 = self.orientation
        w2, x2, y2, z2 = other.orientation
        q = (
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        )
        stamp = max(self.stamp_s, other.stamp_s)
        return Pose((float(pos[0]), float(pos[1]), float(pos[2])), q, stamp)

    def inverse(self) -> Pose:
        """The inverse transform (a_T_b -> b_T_a), same stamp."""
        rot = self.rotation_matrix()
        pos = -(rot.T @ np.asarray(self.position))
        w, x, y, z = self.orientation
        return Pose((float(pos[0]), float(pos[1]), float(pos[2])), (w, -x, -y, -z), self.stamp_s)

    def transform_points(self, points_body: FloatArray) -> F32:
        """Map (N, 3) points from the body frame to the world frame; returns float32 (N, 3)."""
        pts = np.asarray(points_body, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"points must have shape (N, 3), got {pts.shape}")
        out = pts @ self.rotation_matrix().T + np.asarray(self.position)
        return out.astype(np.float32)


def interpolate_pose(a: Pose, b: Pose, stamp_s: float) -> Pose:
    """The pose at `stamp_s` between `a` and `b` (linear in position, spherical-linear in
    orientation; clamped to [a.stamp_s, b.stamp_s]), as TF interpolates a transform."""
    span = b.stamp_s - a.stamp_s
    t = 0.0 if span <= 0 else min(max((stamp_s - a.stamp_s) / span, 0.0), 1.0)
    pa, pb = np.asarray(a.position), np.asarray(b.position)
    pos = pa + t * (pb - pa)
    qa, qb = np.asarray(a.orientation), np.asarray(b.orientation)
    dot = float(qa @ qb)
    if dot < 0:
        qb, dot = -qb, -dot
    if dot > 0.9995:
        q = qa + t * (qb - qa)
    else:
        theta = math.acos(min(dot, 1.0))
        q = (math.sin((1 - t) * theta) * qa + math.sin(t * theta) * qb) / math.sin(theta)
    return Pose(
        (float(pos[0]), float(pos[1]), float(pos[2])),
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        a.stamp_s + t * span if span > 0 else a.stamp_s,
    )


FIXED_FRAMES = ("odom", "world", "map")
"""Frames a map may be built in: fixed frames, not a sensor's. On a robot the map lives in
"odom" (odom -> base_link -> lidar, as TF names them)."""


@dataclass(frozen=True, slots=True)
class PointCloud:
    """A LiDAR scan: (N, 3) float32 points in `frame`, taken at `stamp_s`.

    Non-finite points are allowed here (sensors produce them); consumers drop and count them.
    """

    points: F32
    frame: str = "world"
    stamp_s: float = 0.0

    def __post_init__(self) -> None:
        _check_array("PointCloud.points", self.points, 2, 3, np.float32)
        if not isinstance(self.frame, str) or not self.frame:
            raise InputError(f"PointCloud.frame must be a non-empty string, got {self.frame!r}")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def to_world(self, pose: Pose) -> PointCloud:
        """The same points in the world frame, given the pose of `frame` in the world."""
        return PointCloud(pose.transform_points(self.points), "world", self.stamp_s)

    def transformed(self, pose: Pose, frame: str) -> PointCloud:
        """The same points in `frame`, given the pose of this cloud's frame in `frame`."""
        return PointCloud(pose.transform_points(self.points), frame, self.stamp_s)


@dataclass(frozen=True, slots=True)
class ImuBatch:
    """A run of IMU samples in the body frame.

    Attributes:
        stamps_s: (N,) float64 sample times in seconds, non-decreasing.
        linear_acceleration: (N, 3) float32 specific force in m/s^2 (gravity included, as an
            accelerometer reports it: about +9.81 on z when level and still).
        angular_velocity: (N, 3) float32 in rad/s.
    """

    stamps_s: F64
    linear_acceleration: F32
    angular_velocity: F32

    def __post_init__(self) -> None:
        _check_array("ImuBatch.stamps_s", self.stamps_s, 1, None, np.float64)
        _check_array("ImuBatch.linear_acceleration", self.linear_acceleration, 2, 3, np.float32)
        _check_array("ImuBatch.angular_velocity", self.angular_velocity, 2, 3, np.float32)
        n = self.stamps_s.shape[0]
        if self.linear_acceleration.shape[0] != n or self.angular_velocity.shape[0] != n:
            raise InputError(
                "ImuBatch arrays must have the same length, got "
                f"{n}, {self.linear_acceleration.shape[0]}, {self.angular_velocity.shape[0]}"
            )

    def __len__(self) -> int:
        return int(self.stamps_s.shape[0])

    @classmethod
    def empty(cls) -> ImuBatch:
        """A batch with no samples."""
        return cls(
            np.zeros(0, np.float64), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
        )

    @classmethod
    def concatenate(cls, batches: list[ImuBatch]) -> ImuBatch:
        """Join batches in the order given."""
        if not batches:
            return cls.empty()
        return cls(
            np.concatenate([b.stamps_s for b in batches]),
            np.concatenate([b.linear_acceleration for b in batches]),
            np.concatenate([b.angular_velocity for b in batches]),
        )


MAX_COORD_M = 1e7
"""Largest |x|, |y| of a map centre, metres (10,000 km; a float64 still resolves 2 nm)."""


def cells_of(length_m: float, resolution_m: float, name: str, even: bool = False) -> int:
    """A length given in metres as a whole number of cells of side `resolution_m`.

    Lengths are configured in metres so that a config stays true at any map resolution; the
    cell count is derived here. Raises ConfigError (naming `name`) when the length is not a
    whole number of cells (to within 1e-6 of a cell), or, with `even`, not an even one: a
    footprint rounded silently would no longer be the one configured.
    """
    if not (math.isfinite(length_m) and length_m > 0):
        raise ConfigError(f"{name} must be a finite length > 0 m, got {length_m!r}")
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ConfigError(f"the resolution must be > 0 m, got {resolution_m!r}")
    x = length_m / resolution_m
    n = int(round(x))
    step = 2 if even else 1
    if n < step or abs(x - n) > 1e-6 or n % step:
        lo = max(step, (int(math.floor(x)) // step) * step)
        kind = "an even number" if even else "a whole number"
        raise ConfigError(
            f"{name} = {length_m:g} m is {x:g} cells of {resolution_m:g} m; it must be {kind} "
            f"of cells, e.g. {lo * resolution_m:g} or {(lo + step) * resolution_m:g} m"
        )
    return n


def lattice_origin(
    center_xy: tuple[float, float], cells: int, resolution_m: float
) -> tuple[int, int]:
    """Integer lattice index (ix, iy) of the lower corner of a `cells`-wide grid centred on
    `center_xy`. Origins are multiples of the resolution, so grids built at the same place agree
    exactly, however the place was reached.

    Raises InputError beyond `MAX_COORD_M` (no map or odometry frame reaches that far; a float
    there has lost centimetre precision)."""
    x, y = float(center_xy[0]), float(center_xy[1])
    if not (abs(x) <= MAX_COORD_M and abs(y) <= MAX_COORD_M):
        raise InputError(f"position {(x, y)!r} is beyond +-{MAX_COORD_M:g} m or not finite")
    ix = math.floor(center_xy[0] / resolution_m - cells / 2)
    iy = math.floor(center_xy[1] / resolution_m - cells / 2)
    return ix, iy


class CellIndex(NamedTuple):
    """A (row, col) grid index; row follows y, col follows x."""

    row: int
    col: int


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Geometry of a square-celled grid in the world frame.

    Every field is given: a grid's geometry comes from whoever owns the grid (the map's from
    `GridMapConfig`, the global map's from `GlobalMapConfig`), never from a default here.

    Attributes:
        resolution_m: cell side in metres.
        shape: (rows, cols); rows follow +y, cols follow +x.
        origin_xy: world (x, y) of the corner of cell (0, 0) (its lowest x and y), metres.
    """

    resolution_m: float
    shape: tuple[int, int]
    origin_xy: tuple[float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise InputError(f"GridSpec.resolution_m must be > 0, got {self.resolution_m!r}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise InputError(f"GridSpec.shape must be two positive ints, got {self.shape!r}")
        if len(self.origin_xy) != 2 or not all(math.isfinite(v) for v in self.origin_xy):
            raise InputError(
                f"GridSpec.origin_xy must be two finite floats, got {self.origin_xy!r}"
            )
        object.__setattr__(self, "shape", (int(self.shape[0]), int(self.shape[1])))
        object.__setattr__(self, "origin_xy", (float(self.origin_xy[0]), float(self.origin_xy[1])))

    @classmethod
    def centered(
        cls, center_xy: tuple[float, float], size_m: float, resolution_m: float
    ) -> GridSpec:
        """A square grid of side `size_m` centred on `center_xy`, origin snapped to the cell lattice."""
        n = int(round(size_m / resolution_m))
        ix, iy = lattice_origin(center_xy, n, resolution_m)
        return cls(resolution_m, (n, n), (ix * resolution_m, iy * resolution_m))

    @property
    def size_m(self) -> tuple[float, float]:
        """(width along x, height along y) in metres."""
        return self.shape[1] * self.resolution_m, self.shape[0] * self.resolution_m

    @property
    def center_xy(self) -> tuple[float, float]:
        """World (x, y) of the grid's centre."""
        w, h = self.size_m
        return self.origin_xy[0] + w / 2, self.origin_xy[1] + h / 2

    def world_to_index(self, xy: FloatArray) -> npt.NDArray[np.int64]:
        """(N, 2) world (x, y) -> (N, 2) (row, col) indices; may fall outside the grid."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin_xy[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin_xy[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=1)

    def index_to_world(self, rc: FloatArray) -> F64:
        """(N, 2) (row, col) -> (N, 2) world (x, y) of the cell centres."""
        rc = np.asarray(rc, dtype=np.float64).reshape(-1, 2)
        x = self.origin_xy[0] + (rc[:, 1] + 0.5) * self.resolution_m
        y = self.origin_xy[1] + (rc[:, 0] + 0.5) * self.resolution_m
        return np.stack([x, y], axis=1)

    def contains(self, rc: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """(N,) mask of the indices that fall inside the grid."""
        rc = np.asarray(rc).reshape(-1, 2)
        return (
            (rc[:, 0] >= 0)
            & (rc[:, 0] < self.shape[0])
            & (rc[:, 1] >= 0)
            & (rc[:, 1] < self.shape[1])
        )

    def cell_centers(self) -> tuple[F64, F64]:
        """Two (rows, cols) arrays: the world x and y of every cell centre."""
        xs = self.origin_xy[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution_m
        ys = self.origin_xy[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution_m
        gx, gy = np.meshgrid(xs, ys)
        return gx, gy
