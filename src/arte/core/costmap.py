"""The costmap the planner reads: cost, uncertainty, lethal and unknown masks on a `GridSpec`.

numpy only, in `core`: the costmap builders (`arte.costmap`) write it, the planning layer reads
it, and neither needs the other."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.errors import InputError
from arte.core.types import F32, GridSpec

OCC_UNKNOWN = -1
OCC_FREE_MAX = 99
OCC_LETHAL = 100


@dataclass(frozen=True, slots=True)
class Costmap:
    """A traversability costmap.

    Attributes:
        spec: grid geometry (row = y, col = x).
        cost: (H, W) float32 expected traversability cost in [0, 1] (0 easiest).
        uncertainty: (H, W) float32 in [0, 1] (normalised predictive entropy; 0 = certain).
        lethal: (H, W) bool, cells the robot must not enter (the constraint map).
        unknown: (H, W) bool, cells with no observation.
    """

    spec: GridSpec
    cost: F32
    uncertainty: F32
    lethal: npt.NDArray[np.bool_]
    unknown: npt.NDArray[np.bool_]

    def __post_init__(self) -> None:
        shape = self.spec.shape
        for name, dtype in (
            ("cost", np.float32),
            ("uncertainty", np.float32),
            ("lethal", np.bool_),
            ("unknown", np.bool_),
        ):
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != dtype:
                got = (
                    f"{arr.shape} {arr.dtype}"
                    if isinstance(arr, np.ndarray)
                    else type(arr).__name__
                )
                raise InputError(
                    f"Costmap.{name} must be a {shape} {np.dtype(dtype).name} array, got {got}"
                )
        for name in ("cost", "uncertainty"):
            arr = getattr(self, name)
            finite = np.isfinite(arr)
            if not finite.all() or arr.min(initial=0.0) < 0.0 or arr.max(initial=0.0) > 1.0:
                raise InputError(
                    f"Costmap.{name} must be finite and in [0, 1], got range "
                    f"[{np.nanmin(arr):.3g}, {np.nanmax(arr):.3g}] with "
                    f"{int((~finite).sum())} non-finite cells"
                )

    @classmethod
    def empty(cls, spec: GridSpec) -> Costmap:
        """A costmap where every cell is unknown."""
        h, w = spec.shape
        return cls(
            spec,
            np.zeros((h, w), np.float32),
            np.ones((h, w), np.float32),
            np.zeros((h, w), np.bool_),
            np.ones((h, w), np.bool_),
        )

    def traversal_cost(self, unknown_cost: float = 1.0) -> F32:
        """(H, W) float32 cost for a planner: `cost`, `unknown_cost` where unknown, inf where lethal."""
        out = np.where(self.unknown, np.float32(unknown_cost), self.cost).astype(np.float32)
        out[self.lethal] = np.inf
        return out

    def cost_at(self, xy: npt.ArrayLike, unknown_cost: float = 1.0) -> F32:
        """(N,) planner cost at world points (x, y); inf outside the map or on lethal cells."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rc = self.spec.world_to_index(pts)
        inside = self.spec.contains(rc)
        out = np.full(pts.shape[0], np.inf, np.float32)
        r, c = rc[inside, 0], rc[inside, 1]
        out[inside] = self.traversal_cost(unknown_cost)[r, c]
        return out

    def to_occupancy(self) -> npt.NDArray[np.int8]:
        """(H, W) int8 in nav_msgs/OccupancyGrid's convention.

        0..99 scale the cost of free cells, 100 is lethal, -1 unknown (lethal wins over unknown).
        Row-major from the cell at `spec.origin_xy`, rows along +y: the message's `data` is
        `to_occupancy().ravel()` with `info.width = W`, `info.height = H`.
        """
        occ = np.rint(self.cost * OCC_FREE_MAX).astype(np.int8)
        occ[self.unknown] = OCC_UNKNOWN
        occ[self.lethal] = OCC_LETHAL
        return occ

    @classmethod
    def from_occupancy(cls, spec: GridSpec, occupancy: npt.NDArray[np.integer]) -> Costmap:
        """Read an (H, W) occupancy grid back (uncertainty is unknown there: set to 1 where unknown)."""
        occ = np.asarray(occupancy)
        if occ.shape != spec.shape:
            raise InputError(f"occupancy must have shape {spec.shape}, got {occ.shape}")
        if occ.size and (occ.min() < -1 or occ.max() > 100):
            raise InputError(
                f"occupancy values must lie in [-1, 100], got [{occ.min()}, {occ.max()}]"
            )
        unknown = occ == OCC_UNKNOWN
        lethal = occ == OCC_LETHAL
        cost = (np.where(unknown | lethal, 0, occ) / OCC_FREE_MAX).astype(np.float32)
        cost[lethal] = 1.0
        return cls(spec, cost, unknown.astype(np.float32), lethal, unknown)


def costmap_arrays(prefix: str, cm: Costmap) -> dict[str, np.ndarray]:
    """`cm` as named arrays for an `.npz` holding several costmaps (a Table II run's
    `maps/<key>.npz`: "final" and "planner"): `<prefix>_cost`, `_uncertainty` (float16),
    `_lethal`, `_unknown` (bool), `_grid` (resolution, rows, cols, origin x, origin y)."""
    return {
        f"{prefix}_cost": cm.cost.astype(np.float16),
        f"{prefix}_uncertainty": cm.uncertainty.astype(np.float16),
        f"{prefix}_lethal": cm.lethal,
        f"{prefix}_unknown": cm.unknown,
        f"{prefix}_grid": np.array(
            [cm.spec.resolution_m, *cm.spec.shape, *cm.spec.origin_xy], np.float64
        ),
    }


def load_costmap(z: Mapping[str, np.ndarray], prefix: str) -> Costmap:
    """The costmap `prefix` of arrays `costmap_arrays` wrote (an opened `.npz` or a dict)."""
    res, rows, cols, x0, y0 = (float(v) for v in z[f"{prefix}_grid"])
    spec = GridSpec(res, (int(rows), int(cols)), (x0, y0))
    return Costmap(
        spec,
        z[f"{prefix}_cost"].astype(np.float32),
        z[f"{prefix}_uncertainty"].astype(np.float32),
        z[f"{prefix}_lethal"].astype(bool),
        z[f"{prefix}_unknown"].astype(bool),
    )


def to_odom(xy: npt.ArrayLike, odom_to_world: npt.ArrayLike) -> np.ndarray:
    """(N, 2) world points into the odometry frame of (x, y, yaw) `odom_to_world`."""
    x, y, yaw = (float(v) for v in np.asarray(odom_to_world).reshape(3))
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(xy, np.float64).reshape(-1, 2) - (x, y)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
