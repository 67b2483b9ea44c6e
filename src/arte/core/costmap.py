"""The costmap the planner reads: cost, uncertainty, lethal and unknown masks on a `GridSpec`.

numpy only, in `core`: the costmap builders (`arte.costmap`) write it, the planning layer reads
it, and neither needs the other. The one costmap file format (`write_costmaps`, `read_costmap`)
lives here too, so the studies, the bag tools and the benchmarks read each other's files."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arte.core.errors import InputError
from arte.core.io import atomic_write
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
        observed: (H, W) float32 in [0, 1], the share of each cell's footprint the map had
            observed when the cost was computed (a cell whose wheel patches were seen whole:
            1), or None where the builder does not say. The global map keeps the best-observed
            value of a cell (`planning.GlobalCostmap`).
    """

    spec: GridSpec
    cost: F32
    uncertainty: F32
    lethal: npt.NDArray[np.bool_]
    unknown: npt.NDArray[np.bool_]
    observed: F32 | None = None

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
        if self.observed is not None:
            obs = self.observed
            if not isinstance(obs, np.ndarray) or obs.shape != shape or obs.dtype != np.float32:
                got = (
                    f"{obs.shape} {obs.dtype}"
                    if isinstance(obs, np.ndarray)
                    else type(obs).__name__
                )
                raise InputError(f"Costmap.observed must be a {shape} float32 array, got {got}")
        for name in ("cost", "uncertainty", "observed"):
            arr = getattr(self, name)
            if arr is None:
                continue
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


# Costmap files.
#
# The one costmap file format of the studies and tools: costmaps as named arrays of an `.npz`.
#
# A file holds one or more costmaps, each under a prefix ("final" and "planner" in a Table II
# run's `maps/<key>.npz`; none in a bag run's `costmaps/costmap_<stamp>.npz`), beside any other
# arrays the writer adds (a trajectory, a stamp). A costmap `p` is five arrays:
#
# - `p_cost`, `p_uncertainty`: float, `precision` of the writer (float16: a study's many maps,
#   to a few 1e-4 on the [0, 1] scale; float32: a bag's snapshots, as the loop made them);
# - `p_lethal`, `p_unknown`: bool;
# - `p_grid`: float64 (resolution m, rows, cols, origin x, origin y), the `GridSpec`.
#
# Without a prefix the names are bare (`cost`, ..., `grid`). `read_costmap` also reads the bag
# snapshots written before this format (bare `cost`, `uncertainty`, `lethal`, `unknown` with
# `origin_xy` and `resolution_m` in place of `grid`), so every old file stays readable.

LAYERS = ("cost", "uncertainty", "lethal", "unknown", "grid")
"""The arrays of one costmap, in the order they are written (and `p_observed`, float16, where
the costmap has its observed shares)."""


def _name(prefix: str, layer: str) -> str:
    return f"{prefix}_{layer}" if prefix else layer


def costmap_arrays(
    cm: Costmap, prefix: str = "", precision: npt.DTypeLike = np.float16
) -> dict[str, np.ndarray]:
    """`cm` as the named arrays of "Costmap files" (above), its float layers as `precision`."""
    out = {
        _name(prefix, "cost"): cm.cost.astype(precision),
        _name(prefix, "uncertainty"): cm.uncertainty.astype(precision),
        _name(prefix, "lethal"): cm.lethal,
        _name(prefix, "unknown"): cm.unknown,
        _name(prefix, "grid"): np.array(
            [cm.spec.resolution_m, *cm.spec.shape, *cm.spec.origin_xy], np.float64
        ),
    }
    if cm.observed is not None:
        out[_name(prefix, "observed")] = cm.observed.astype(precision)
    return out


def write_costmaps(
    path: str | os.PathLike[str],
    costmaps: Mapping[str, Costmap],
    precision: npt.DTypeLike = np.float16,
    **extra: npt.ArrayLike,
) -> Path:
    """Write `costmaps` (prefix -> costmap; "" for one without a prefix) and the `extra` arrays
    as one compressed `.npz` at `path`, atomically (a crash leaves the old file or the new)."""
    arrays: dict[str, npt.ArrayLike] = {}
    for prefix, cm in costmaps.items():
        arrays.update(costmap_arrays(cm, prefix, precision))
    clash = sorted(set(arrays) & set(extra))
    if clash:
        raise InputError(f"{path}: extra arrays {clash} would overwrite a costmap's")
    arrays.update(extra)
    return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]


def read_costmap(z: Mapping[str, np.ndarray], prefix: str = "") -> Costmap:
    """The costmap `prefix` of an opened `.npz` (or a dict) in this format, or without a
    prefix in the bag snapshots' earlier one ("Costmap files", above); as float32. InputError
    naming the arrays there when it holds neither."""
    names = {layer: _name(prefix, layer) for layer in LAYERS}
    if names["grid"] in z:
        res, rows, cols, x0, y0 = (float(v) for v in z[names["grid"]])
        spec = GridSpec(res, (int(rows), int(cols)), (x0, y0))
    elif not prefix and "origin_xy" in z and "resolution_m" in z and "cost" in z:
        x0, y0 = (float(v) for v in np.asarray(z["origin_xy"]).reshape(2))
        spec = GridSpec(float(z["resolution_m"]), tuple(z["cost"].shape), (x0, y0))
    else:
        raise InputError(
            f"no costmap {prefix or '(no prefix)'!r} here; the arrays are "
            f"{', '.join(sorted(z)) or 'none'}"
        )
    observed = _name(prefix, "observed")
    return Costmap(
        spec,
        z[names["cost"]].astype(np.float32),
        z[names["uncertainty"]].astype(np.float32),
        z[names["lethal"]].astype(bool),
        z[names["unknown"]].astype(bool),
        np.clip(z[observed].astype(np.float32), 0, 1) if observed in z else None,
    )


def has_costmap(z: Mapping[str, np.ndarray], prefix: str) -> bool:
    """Whether `z` holds costmap `prefix` in this format."""
    return _name(prefix, "grid") in z and _name(prefix, "cost") in z


def to_odom(xy: npt.ArrayLike, odom_to_world: npt.ArrayLike) -> np.ndarray:
    """(N, 2) world points into the odometry frame of (x, y, yaw) `odom_to_world`."""
    x, y, yaw = (float(v) for v in np.asarray(odom_to_world).reshape(3))
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(xy, np.float64).reshape(-1, 2) - (x, y)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
