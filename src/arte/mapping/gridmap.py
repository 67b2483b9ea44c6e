"""The rolling LiDAR grid map (paper Sec. IV-B) and the constraint map (Sec. IV-D).

The map keeps per-cell moments of the points it has seen, not the points, so every layer can be
computed at any time. It follows the robot as a circular buffer (as ANYbotics' grid_map does):
moving by k cells clears k rows or columns and changes an offset; nothing else is copied.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

from arte.core.errors import InputError
from arte.core.robot import RobotGeometry
from arte.core.types import F32, FIXED_FRAMES, GridSpec, PointCloud, Pose, lattice_origin
from arte.mapping import _kernels as k
from arte.mapping.config import GridMapConfig

LAYER_NAMES = (
    "elevation",
    "slope",
    "roughness",
    "count",
    "max_height",
    "height",
    "surface_slope",
    "surface_roughness",
)
"""Float32 layers that `layers()` returns (plus the boolean `known` mask)."""

EVIDENCE_NAMES = ("pass_through", "near_returns", "scans")
"""Float32 constraint evidence layers that `layers()` returns (plus the `traversed` mask)."""


@dataclass(frozen=True, slots=True)
class InsertStats:
    """Counters of what `GridMap.insert` received and what it kept.

    Attributes:
        clouds: calls to insert (empty clouds included).
        empty_clouds: calls with no points.
        received: points received in total.
        inserted: points accumulated into a cell.
        nonfinite: points with a NaN or infinite coordinate.
        outside: finite points outside the map's footprint.
        out_of_band: points implausibly far above or below the robot.
    """

    clouds: int = 0
    empty_clouds: int = 0
    received: int = 0
    inserted: int = 0
    nonfinite: int = 0
    outside: int = 0
    out_of_band: int = 0

    @property
    def dropped(self) -> int:
        """Points not inserted, whatever the reason."""
        return self.nonfinite + self.outside + self.out_of_band


@dataclass(frozen=True, slots=True)
class MapLayers:
    """All layers of the map at one instant, in logical order (row = y, col = x).

    Every array is (H, W); float32 layers hold NaN where there is no data.

    Attributes:
        spec: the grid geometry these arrays cover.
        elevation: mean z of the points in the cell, metres.
        slope: angle between vertical and the PCA surface normal of the cell and its 8
            neighbours, radians.
        roughness: standard deviation of z in the cell, metres.
        count: number of points accumulated in the cell.
        max_height: highest z seen in the cell, metres.
        height: elevation above the local ground estimate (lowest elevation within
            `ground_radius_m`), metres, >= 0.
        surface_slope: angle from vertical of the normal of a least-squares plane through the
            elevations of the known cells in the `slope_window_m` window (NaN where too few
            are known; all NaN with `cn="cell"`), radians.
        surface_roughness: RMS of the elevations about the plane of the `roughness_window_m`
            window, metres (the same NaN rules).
        known: bool mask of cells with at least one point.
        pass_through: rays that crossed the cell's column below its highest return (each
            traced ray counts `ray_stride`); free-space evidence.
        near_returns: returns from within `confirm_range_m` of the LiDAR (every return of a
            scan inserted without its origin), counted since the footprint last covered it.
        scans: scans that put a return in the cell.
        traversed: bool mask of cells the robot's footprint has covered.
    """

    spec: GridSpec
    elevation: F32
    slope: F32
    roughness: F32
    count: F32
    max_height: F32
    height: F32
    surface_slope: F32
    surface_roughness: F32
    known: npt.NDArray[np.bool_]
    pass_through: F32
    near_returns: F32
    scans: F32
    traversed: npt.NDArray[np.bool_]

    def __getitem__(self, name: str) -> np.ndarray:
        names = (*LAYER_NAMES, "known", *EVIDENCE_NAMES, "traversed")
        if name not in names:
            raise InputError(f"unknown layer {name!r}; layers are {names}")
        return getattr(self, name)


class CostInputs(NamedTuple):
    """What a costmap is computed from, at one instant (`GridMap.cost_inputs`)."""

    layers: MapLayers
    cn: F32
    """C_n (3, H, W) (`nature_cost`)."""
    lethal: npt.NDArray[np.bool_]
    """The constraint mask (H, W) (`constraint_mask`)."""


def _frozen_inputs(layers: MapLayers, cn: F32, lethal: npt.NDArray[np.bool_]) -> CostInputs:
    """`CostInputs` with its mask read-only (cached and shared, as the layers are; C_n stays
    writeable, as `nature_cost`'s is, for `torch.from_numpy`: copy it before writing)."""
    lethal.flags.writeable = False
    return CostInputs(layers, cn, lethal)


class GridMap:
    """A rolling local grid map with named float32 layers.

    Args:
        config: geometry, filtering and cost normalisers.
        center_xy: world (x, y) the map starts centred on, metres.
        robot_z: the robot's height, metres, for the plausibility band of `insert`.
        z_ref: height the moments are stored relative to (keeps them precise at any altitude).

    Attributes:
        helper: an executor with one thread that the map may run its independent kernels on
            (None, the default: everything on the calling thread). With one, `insert` leaves
            the scan's ray walk to it (settled by the next call that reads the evidence), and
            `layers` runs the plane fit on it beside the erosion and the copies: the same
            arrays, the same bits, less time where a second core is free. The helper thread
            must have set numba's threads as the caller's (`core.threads.set_threads`).
    """

    def __init__(
        self,
        config: GridMapConfig | None = None,
        center_xy: tuple[float, float] = (0.0, 0.0),
        robot_z: float = 0.0,
        z_ref: float | None = None,
    ) -> None:
        self.config = config or GridMapConfig()
        n = self.config.cells
        res = self.config.resolution_m
        self._origin_idx = lattice_origin(center_xy, n, res)
        self._spec = GridSpec(res, (n, n), (self._origin_idx[0] * res, self._origin_idx[1] * res))
        self._robot_z = float(robot_z)
        self._z_ref = float(robot_z if z_ref is None else z_ref)
        self._acc = np.zeros((n, n, k.N_MOMENTS), dtype=np.float64)
        self._zmax = np.full((n, n), -np.inf, dtype=np.float32)
        # Layers in storage order, brought up to date where `_dirty` flags changed moments.
        self._dirty = np.ones((n, n), dtype=np.uint8)
        self._all_dirty = True  # every cell: the whole-map kernel is faster than the sparse one
        self._near = np.zeros((n, n), dtype=np.uint8)
        self._gst = np.zeros((n, n, k.N_MOMENTS), dtype=np.float64)
        self._store = {
            name: np.full((n, n), np.nan, dtype=np.float32)
            for name in ("elevation", "slope", "roughness", "count", "max_height")
        }
        # The plane fit (storage order): its two layers, each cell's row segment sums, the
        # cells whose elevation changed since the last fit, and a scratch mask (`_near` is the
        # other; both kernels leave their scratch masks zero).
        self._surf = {
            name: np.full((n, n), np.nan, dtype=np.float32)
            for name in ("surface_slope", "surface_roughness")
        }
        self._pf_rows = np.zeros((n, n, k.PF_ROW), dtype=np.float64)
        self._pf_changed = np.zeros((n, n), dtype=np.uint8)
        self._pf_fit = np.zeros((n, n), dtype=np.uint8)
        # Constraint evidence (storage order): counters and the id of the last scan per cell.
        self._ev = np.zeros((k.EV_LAYERS, n, n), dtype=np.float32)
        self._last = np.full((n, n), -1, dtype=np.int64)
        self._scan_id = 0
        self._rays_walked = 0
        self._r0 = 0
        self._c0 = 0
        self._counts = np.zeros(4, dtype=np.int64)
        # The bucketed insert's scratch (`k.SCRATCH_PER_POINT` int32 a point), kept for the next
        # large cloud: the largest cloud's, so 20 bytes a point of it.
        self._scratch = np.zeros(0, dtype=np.int32)
        self._clouds = 0
        self._empty = 0
        self._received = 0
        self._layers: MapLayers | None = None
        self._inputs: CostInputs | None = None
        self.helper: Executor | None = None
        self._rays: Future[int] | None = None  # the last scan's ray walk, on the helper
        # the evidence in logical order after it, copied on the helper too (`layers` takes it)
        self._evidence: Future[tuple[dict[str, F32], npt.NDArray[np.bool_]]] | None = None

    def _settle(self) -> None:
        """Wait for the ray walk left to the helper (its error raised here) and drop the copy
        of the evidence made after it; every method that reads or writes the evidence or the
        heights calls this first."""
        self._settle_rays()
        copies, self._evidence = self._evidence, None
        if copies is not None:
            copies.result()

    def _settle_rays(self) -> None:
        rays, self._rays = self._rays, None
        if rays is not None:
            self._rays_walked += rays.result()

    def _evidence_layers(self) -> tuple[dict[str, F32], npt.NDArray[np.bool_]]:
        """The evidence layers (`EVIDENCE_NAMES`) and the traversed mask, in logical order."""
        ev = {}
        for name, q in zip(EVIDENCE_NAMES, (k.EV_PASS, k.EV_NEAR, k.EV_SCANS), strict=True):
            ev[name] = np.empty((self._spec.shape), np.float32)
            k.to_logical(self._ev[q], self._r0, self._c0, ev[name])
        trav = np.empty(self._spec.shape, np.float32)
        k.to_logical(self._ev[k.EV_TRAVERSED], self._r0, self._c0, trav)
        return ev, trav > 0

    @property
    def rays_walked(self) -> int:
        """Rays the free-space evidence has traced so far."""
        self._settle()
        return self._rays_walked

    # -- geometry ---------------------------------------------------------------------------
    @property
    def spec(self) -> GridSpec:
        """The grid geometry the map covers now."""
        return self._spec

    @property
    def robot_z(self) -> float:
        """The robot height used for the plausibility band, metres."""
        return self._robot_z

    def move_to(
        self, pose: Pose | tuple[float, float] | tuple[float, float, float]
    ) -> tuple[int, int]:
        """Recentre the map on the robot; returns the shift in (rows, cols).

        Cells that leave the footprint are forgotten; all others keep their data. The cost is
        proportional to the rows and columns that change, not to the map.
        """
        if isinstance(pose, Pose):
            x, y, z = pose.position
        else:
            if len(pose) not in (2, 3):
                raise InputError(f"move_to needs a Pose or (x, y[, z]), got {pose!r}")
            x, y = float(pose[0]), float(pose[1])
            z = float(pose[2]) if len(pose) == 3 else self._robot_z
        if not all(math.isfinite(v) for v in (x, y, z)):
            raise InputError(f"move_to needs a finite position, got {(x, y, z)!r}")
        self._settle()
        self._robot_z = z
        res = self._spec.resolution_m
        ix, iy = lattice_origin((x, y), self._spec.shape[1], res)
        dc = ix - self._origin_idx[0]
        dr = iy - self._origin_idx[1]
        if dr == 0 and dc == 0:
            return 0, 0
        h, w = self._spec.shape
        if abs(dr) >= h or abs(dc) >= w:
            self._acc[:] = 0.0
            self._zmax[:] = -np.inf
            self._ev[:] = 0.0
            self._last[:] = -1
            self._all_dirty = True
            self._r0 = self._c0 = 0
        else:
            none = np.zeros(0, np.int64)
            if dr:
                rows = (self._r0 + (np.arange(dr) if dr > 0 else np.arange(h + dr, h))) % h
                k.clear_rows(self._acc, self._zmax, self._dirty, rows.astype(np.int64))
                k.clear_evidence(self._ev, self._last, rows.astype(np.int64), none)
                self._r0 = (self._r0 + dr) % h
            if dc:
                cols = (self._c0 + (np.arange(dc) if dc > 0 else np.arange(w + dc, w))) % w
                k.clear_cols(self._acc, self._zmax, self._dirty, cols.astype(np.int64))
                k.clear_evidence(self._ev, self._last, none, cols.astype(np.int64))
                self._c0 = (self._c0 + dc) % w
        self._origin_idx = (ix, iy)
        self._spec = GridSpec(res, self._spec.shape, (ix * res, iy * res))
        self._layers = self._inputs = None
        return dr, dc

    # -- input ------------------------------------------------------------------------------
    def insert(
        self,
        points: PointCloud | F32,
        robot_z: float | None = None,
        origin: Sequence[float] | None = None,
    ) -> int:
        """Accumulate points of the map's fixed frame; returns how many were inserted.

        The map is frame-agnostic: it lives in whatever fixed frame its points and poses are
        given in (on a robot "odom"; in tests often "world").

        Args:
            points: a `PointCloud` in a fixed frame (`FIXED_FRAMES`), or an (N, 3) float32 array.
            robot_z: the robot's height now (defaults to the last `move_to`), metres; points
                more than `z_below_robot_m` below or `z_above_robot_m` above it are dropped.
            origin: the LiDAR's (x, y, z) in the same frame when it took the scan. It gives
                the constraint evidence its rays (free space) and ranges (near returns);
                without it a scan adds no free-space evidence and all its returns count as
                near (their range is unknown: a cloud merged from many places).

        Each call is one scan for the constraint evidence (`GridMapConfig.constraint`).

        Non-finite points, points outside the map and implausible heights are dropped and counted
        in `stats`; an empty cloud is counted. Wrong types, shapes or dtypes raise `InputError`.

        A cloud of `_kernels.BUCKET_MIN_POINTS` (32,768) points or more is sorted into bands of storage
        rows first, in scratch memory the map keeps for the next such cloud (20 bytes a point
        of the largest; `clear` frees it).
        """
        if isinstance(points, PointCloud):
            if points.frame not in FIXED_FRAMES:
                raise InputError(
                    f"GridMap.insert needs points in a fixed frame ({', '.join(FIXED_FRAMES)}), "
                    f"got frame {points.frame!r}; transform them first (PointCloud.transformed)"
                )
            pts = points.points
        elif isinstance(points, np.ndarray):
            if points.ndim != 2 or points.shape[1] != 3:
                raise InputError(f"points must have shape (N, 3), got {points.shape}")
            if points.dtype != np.float32:
                raise InputError(f"points must have dtype float32, got {points.dtype}")
            pts = points
        else:
            raise InputError(
                f"points must be a PointCloud or an (N, 3) float32 array, got {type(points).__name__}"
            )
        if robot_z is not None and not math.isfinite(robot_z):
            raise InputError(f"robot_z must be finite, got {robot_z!r}")
        sensor = np.zeros(3, np.float64)
        if origin is not None:
            try:
                sensor = np.asarray(origin, dtype=np.float64).reshape(3)
            except (TypeError, ValueError) as exc:
                raise InputError(f"origin must be (x, y, z), got {origin!r}") from exc
            if not np.isfinite(sensor).all():
                raise InputError(f"origin must be finite, got {origin!r}")
        self._settle()
        self._clouds += 1
        n = pts.shape[0]
        self._received += n
        if n == 0:
            self._empty += 1
            return 0
        if not pts.flags.c_contiguous:
            pts = np.ascontiguousarray(pts)
        rz = self._robot_z if robot_z is None else float(robot_z)
        before = int(self._counts[k.STAT_INSERTED])
        cfg = self.config
        evidence = cfg.constraint == "evidence"  # each call is one scan for the evidence
        if evidence:
            self._scan_id += 1
        z_lo, z_hi = rz - cfg.z_below_robot_m, rz + cfg.z_above_robot_m
        ox, oy = self._spec.origin_xy
        res = self._spec.resolution_m
        if n >= k.BUCKET_MIN_POINTS and self._scratch.shape[0] < k.SCRATCH_PER_POINT * n:
            self._scratch = np.empty(k.SCRATCH_PER_POINT * n, np.int32)
        k.insert_points(
            pts, ox, oy, res, self._z_ref, z_lo, z_hi, self._r0, self._c0,
            self._acc, self._zmax, self._dirty, self._counts,
            evidence, sensor, origin is not None, cfg.confirm_range_m, self._scan_id,
            self._ev, self._last, self._scratch,
        )  # fmt: skip
        if evidence and origin is not None:
            # the walk writes the pass-through evidence only and reads the heights the insert
            # wrote: the layers' kernels (which neither read the one nor write the other) can
            # run beside it
            walk = (
                pts, ox, oy, res, z_lo, z_hi, self._r0, self._c0, sensor, cfg.ray_stride,
                cfg.ray_end_skip_m, cfg.ray_top_margin_m, self._zmax, self._ev,
            )  # fmt: skip
            if self.helper is None:
                self._rays_walked += k.walk_rays(*walk)
            else:
                self._rays = self.helper.submit(k.walk_rays, *walk)
        if self.helper is not None:  # the evidence is final for this scan: copied next
            self._evidence = self.helper.submit(self._evidence_layers)
        self._layers = self._inputs = None
        return int(self._counts[k.STAT_INSERTED]) - before

    def mark_traversed(
        self,
        pose: Pose | tuple[float, float, float],
        footprint: RobotGeometry | tuple[float, float],
    ) -> int:
        """Footprint supervision: the cells under the robot's body at `pose` are traversable.

        Args:
            pose: the base's pose in the map's frame, or (x, y, yaw).
            footprint: the body (a `RobotGeometry`: its length and width) or (length_m,
                width_m), centred on the base.

        A marked cell is not lethal (`GridMapConfig.constraint` "evidence") until
        `traversed_min_returns` near returns have come since the footprint last covered it.
        Returns the cells marked (those inside the map).
        """
        if isinstance(pose, Pose):
            x, y, _ = pose.position
            yaw = pose.yaw_rad
        else:
            if len(pose) != 3:
                raise InputError(f"mark_traversed needs a Pose or (x, y, yaw), got {pose!r}")
            x, y, yaw = (float(v) for v in pose)
        if isinstance(footprint, RobotGeometry):
            length, width = footprint.length_m, footprint.width_m
        else:
            length, width = (float(v) for v in footprint)
        if not all(math.isfinite(v) for v in (x, y, yaw, length, width)) or min(length, width) <= 0:
            raise InputError(
                f"mark_traversed needs a finite pose and a footprint > 0, got "
                f"{(x, y, yaw)!r}, {(length, width)!r}"
            )
        self._settle()
        n = k.mark_footprint(
            float(x),
            float(y),
            math.cos(yaw),
            math.sin(yaw),
            0.5 * length,
            0.5 * width,
            self._spec.origin_xy[0],
            self._spec.origin_xy[1],
            self._spec.resolution_m,
            self._r0,
            self._c0,
            self._ev,
        )
        if n:
            self._layers = self._inputs = None
        return int(n)

    @property
    def stats(self) -> InsertStats:
        """What `insert` has received and dropped so far."""
        c = self._counts
        return InsertStats(
            clouds=self._clouds,
            empty_clouds=self._empty,
            received=self._received,
            inserted=int(c[k.STAT_INSERTED]),
            nonfinite=int(c[k.STAT_NONFINITE]),
            outside=int(c[k.STAT_OUTSIDE]),
            out_of_band=int(c[k.STAT_OUT_OF_BAND]),
        )

    def state_dict(self) -> dict[str, object]:
        """The map's contents as arrays and plain values (copies), for checkpoints."""
        self._settle()
        return {
            "acc": self._acc.copy(),
            "zmax": self._zmax.copy(),
            "evidence": self._ev.copy(),
            "last_scan": self._last.copy(),
            "scan_id": self._scan_id,
            "offset": (self._r0, self._c0),
            "origin_idx": self._origin_idx,
            "robot_z": self._robot_z,
            "z_ref": self._z_ref,
            "resolution_m": self._spec.resolution_m,
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore `state_dict()`'s output; InputError (and no change) if it does not fit."""
        try:
            acc = np.asarray(state["acc"], dtype=np.float64)
            zmax = np.asarray(state["zmax"], dtype=np.float32)
            r0, c0 = (int(v) for v in state["offset"])  # type: ignore[attr-defined]
            ix, iy = (int(v) for v in state["origin_idx"])  # type: ignore[attr-defined]
            robot_z = float(state["robot_z"])  # type: ignore[arg-type]
            z_ref = float(state["z_ref"])  # type: ignore[arg-type]
            res = float(state["resolution_m"])  # type: ignore[arg-type]
            # States saved before the constraint evidence existed restore with none.
            ev = np.asarray(state.get("evidence", np.zeros((k.EV_LAYERS, *zmax.shape))),
                            dtype=np.float32)  # fmt: skip
            last = np.asarray(state.get("last_scan", np.full(zmax.shape, -1)), dtype=np.int64)
            scan_id = int(state.get("scan_id", 0))  # type: ignore[call-overload]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"malformed grid map state ({exc})") from exc
        h, w = self._spec.shape
        if acc.shape != self._acc.shape or zmax.shape != (h, w) or res != self._spec.resolution_m:
            raise InputError(
                f"grid map state is for a {acc.shape[:2]} map at {res} m, this map is "
                f"{(h, w)} at {self._spec.resolution_m} m"
            )
        if ev.shape != self._ev.shape or last.shape != (h, w) or not np.isfinite(ev).all():
            raise InputError(
                f"grid map state's evidence is {ev.shape} (finite: {np.isfinite(ev).all()}), "
                f"this map's {self._ev.shape}"
            )
        if not (0 <= r0 < h and 0 <= c0 < w):
            raise InputError(f"grid map state offset {(r0, c0)} is outside {(h, w)}")
        if not np.isfinite(acc).all() or np.isnan(zmax).any() or np.isposinf(zmax).any():
            raise InputError("grid map state holds NaN or inf moments")
        if not (math.isfinite(robot_z) and math.isfinite(z_ref)):
            raise InputError(f"grid map state has robot_z {robot_z}, z_ref {z_ref}")
        lattice_origin((ix * res, iy * res), 0, res)  # origin within MAX_COORD_M
        self._settle()
        self._acc[:] = acc
        self._zmax[:] = zmax
        self._ev[:] = ev
        self._last[:] = last
        self._scan_id = scan_id
        self._r0, self._c0 = r0, c0
        self._origin_idx = (ix, iy)
        self._spec = GridSpec(res, (h, w), (ix * res, iy * res))
        self._robot_z, self._z_ref = robot_z, z_ref
        self._all_dirty = True
        self._layers = self._inputs = None

    def clear(self) -> None:
        """Forget every point and all constraint evidence (the statistics are kept); free the
        insert's scratch."""
        self._settle()
        self._scratch = np.zeros(0, dtype=np.int32)
        self._acc[:] = 0.0
        self._zmax[:] = -np.inf
        self._ev[:] = 0.0
        self._last[:] = -1
        self._all_dirty = True
        self._layers = self._inputs = None

    # -- output -----------------------------------------------------------------------------
    def layers(self, refresh: bool = False) -> MapLayers:
        """All layers now (cached until the next insert or move; `refresh` recomputes all).

        Only the cells whose points changed since the last call (and their neighbours' slopes,
        and the plane fits whose window holds one) are recomputed; `refresh` recomputes every
        cell (the height above ground is always the whole map's). The arrays are read-only
        copies.
        """
        if self._layers is None or refresh:
            self._layers, self._inputs = self._compute(refresh, with_mask=False), None
        return self._layers

    def cost_inputs(self) -> CostInputs:
        """What a costmap is computed from now: the layers, C_n and the constraint mask
        (`layers`, `nature_cost`, `constraint_mask`; cached as the layers are). With a helper
        the mask is judged while the plane fit runs on it."""
        if self._inputs is None:
            if self._layers is None:
                self._compute(refresh=False, with_mask=True)
            else:
                lay = self._layers
                self._inputs = _frozen_inputs(
                    lay, nature_cost(lay, self.config), constraint_mask(lay, self.config)
                )
        assert self._inputs is not None
        return self._inputs

    def _compute(self, refresh: bool, with_mask: bool) -> MapLayers:
        """The layers (see `layers`), and with `with_mask` the cost inputs (`_inputs`).

        The order lets a helper thread work beside this one: the ray walk `insert` left it
        runs beside the per-cell layers; the plane fit (which reads the stored elevation and
        writes its own arrays; its scratch mask is `_near`, which nothing after it here uses)
        beside the copies, the erosion and the constraint mask (which reads no plane fit)."""
        st = self._store
        res = self._spec.resolution_m
        logical: dict[str, F32] = {}
        whole = refresh or self._all_dirty
        if not whole and self.config.cn == "planefit":  # cells whose elevation may change
            np.bitwise_or(self._pf_changed, self._dirty, out=self._pf_changed)
        if whole:
            self._settle()
            h, w = self._spec.shape
            logical = {name: np.empty((h, w), np.float32) for name in st}
            k.compute_layers(
                self._acc,
                self._zmax,
                self._r0,
                self._c0,
                res,
                self._z_ref,
                self.config.min_points_slope,
                logical["elevation"],
                logical["roughness"],
                logical["slope"],
                logical["count"],
                logical["max_height"],
                max(1, numba.get_num_threads()),
            )
            for name, arr in logical.items():
                k.to_storage(arr, self._r0, self._c0, st[name])
            k.restate_all(self._acc, res, self._gst, self._dirty)
            self._all_dirty = False
        else:
            k.update_layers(
                self._acc,
                self._zmax,
                self._dirty,
                self._near,
                self._gst,
                self._r0,
                self._c0,
                res,
                self._z_ref,
                self.config.min_points_slope,
                st["elevation"],
                st["roughness"],
                st["slope"],
                st["count"],
                st["max_height"],
            )
            logical["elevation"] = np.empty_like(st["elevation"])
            k.to_logical(st["elevation"], self._r0, self._c0, logical["elevation"])
        elevation = logical["elevation"]
        surface_slope = np.empty(self._spec.shape, np.float32)
        surface_rough = np.empty(self._spec.shape, np.float32)
        # The plane fit reads the stored elevation and writes its own arrays (its scratch
        # mask is `_near`, which nothing after it here uses): on the helper, beside the
        # copies, the erosion and the constraint mask (which reads no plane fit).
        fit: Future[None] | None = None
        cn: Future[F32] | None = None
        if self.helper is not None:
            fit = self.helper.submit(
                self._surface_layers, elevation, whole, surface_slope, surface_rough
            )
        try:
            for name, arr in st.items():
                if name not in logical:
                    logical[name] = np.empty_like(arr)
                    k.to_logical(arr, self._r0, self._c0, logical[name])
            count = logical["count"]
            known = count > 0
            height = height_above_ground(elevation, self.config.ground_radius_cells)
            if fit is None:
                self._surface_layers(elevation, whole, surface_slope, surface_rough)
            # the evidence: the helper's copy after the last scan's ray walk (nothing has
            # changed it since: every other change drops that copy), else copied here
            self._settle_rays()
            copies, self._evidence = self._evidence, None
            ev, traversed = self._evidence_layers() if copies is None else copies.result()
            out = MapLayers(
                self._spec,
                elevation,
                logical["slope"],
                logical["roughness"],
                count,
                logical["max_height"],
                height,
                surface_slope,
                surface_rough,
                known,
                ev["pass_through"],
                ev["near_returns"],
                ev["scans"],
                traversed,
            )
            if with_mask and self.helper is not None:  # C_n after the fit, beside the mask
                cn = self.helper.submit(nature_cost, out, self.config)
            lethal = constraint_mask(out, self.config) if with_mask else None
        finally:
            if fit is not None:
                fit.result()  # the plane fit's arrays are complete from here on
        for layer in (*logical.values(), height, surface_slope, surface_rough, *ev.values()):
            layer.flags.writeable = False
        known.flags.writeable = False
        traversed.flags.writeable = False
        self._layers = out
        if lethal is not None:
            c = nature_cost(out, self.config) if cn is None else cn.result()
            self._inputs = _frozen_inputs(out, c, lethal)
        return out

    def _surface_layers(self, elevation: F32, whole: bool, slope: F32, rough: F32) -> None:
        """`surface_layers` of the map into `slope` and `rough` (H, W), the fits redone only
        around the cells whose elevation changed since the last call (`plane_fit_update`),
        all of them if `whole`. A roughness window other than the slope's is fitted over the
        whole map (`plane_fit`)."""
        cfg = self.config
        if cfg.cn != "planefit":
            s_all, r_all = surface_layers(elevation, cfg, self._z_ref)
            np.copyto(slope, s_all)
            np.copyto(rough, r_all)
            return
        sw, rw = cfg.slope_window_m, cfg.roughness_window_m
        slope_st, rough_st = self._surf["surface_slope"], self._surf["surface_roughness"]
        k.plane_fit_update(
            self._store["elevation"], self._pf_changed, self._near, self._pf_fit,
            self._r0, self._c0, self._z_ref, cfg.plane_fit_radius(sw),
            cfg.plane_fit_min_cells(sw), self._spec.resolution_m, self._pf_rows,
            slope_st, rough_st, whole,
        )  # fmt: skip
        self._pf_changed.fill(0)
        k.to_logical(slope_st, self._r0, self._c0, slope)
        if cfg.plane_fit_radius(rw) != cfg.plane_fit_radius(sw):
            _, r_all = plane_fit(
                elevation, cfg.plane_fit_radius(rw), cfg.plane_fit_min_cells(rw),
                self._spec.resolution_m, self._z_ref,
            )  # fmt: skip
            np.copyto(rough, r_all)
        else:
            k.to_logical(rough_st, self._r0, self._c0, rough)

    def nature_cost(self, layers: MapLayers | None = None) -> F32:
        """C_n: (3, H, W) float32 in [0, 1], channels (height, slope, roughness).

        height / h_max_m, slope / slope_max_rad, roughness / r_max_m, each clipped to [0, 1];
        slope and roughness are the plane fit's (`surface_slope`, `surface_roughness`) with
        `cn="planefit"` (default), the cell's (`slope`, `roughness`) with `cn="cell"`.
        Cells with no data (and slopes that cannot be fitted) are 0; read `layers().known`.
        """
        return nature_cost(layers or self.layers(), self.config)

    def constraint_mask(self, layers: MapLayers | None = None) -> npt.NDArray[np.bool_]:
        """(H, W) bool lethal mask (`GridMapConfig.constraint`'s rule; see `constraint_mask`)."""
        return constraint_mask(layers or self.layers(), self.config)


def plane_fit(
    elevation: F32, radius_cells: int, min_cells: int, resolution_m: float, z_ref: float = 0.0
) -> tuple[F32, F32]:
    """(slope, roughness), (H, W) float32: a least-squares plane through the known cells'
    elevations in the (2r+1)² window around each known cell; its normal's angle from vertical
    (radians) and the RMS of the elevations about it (metres, n / (n - 3) corrected). NaN
    where the cell is unknown, fewer than `min_cells` window cells are known, or they lie on a
    line. `z_ref` (a height near the map's) keeps the moments precise at any altitude."""
    e = np.ascontiguousarray(elevation, dtype=np.float32)
    slope = np.empty_like(e)
    rough = np.empty_like(e)
    k.plane_fit(
        e, float(z_ref), int(radius_cells), int(min_cells), float(resolution_m), slope, rough,
        max(1, min(numba.get_num_threads(), e.shape[0])),
    )  # fmt: skip
    return slope, rough


def surface_layers(elevation: F32, config: GridMapConfig, z_ref: float = 0.0) -> tuple[F32, F32]:
    """`MapLayers.surface_slope` and `surface_roughness` of `elevation` under `config` (one fit
    when both windows are equal; all NaN with `cn="cell"`)."""
    if config.cn != "planefit":
        nan = np.full(elevation.shape, np.nan, np.float32)
        return nan, nan.copy()
    res = config.resolution_m
    sw, rw = config.slope_window_m, config.roughness_window_m
    slope, rough = plane_fit(
        elevation, config.plane_fit_radius(sw), config.plane_fit_min_cells(sw), res, z_ref
    )
    if config.plane_fit_radius(rw) != config.plane_fit_radius(sw):
        _, rough = plane_fit(
            elevation, config.plane_fit_radius(rw), config.plane_fit_min_cells(rw), res, z_ref
        )
    return slope, rough


def height_above_ground(elevation: F32, radius_cells: int) -> F32:
    """(H, W) float32: elevation minus the lowest known elevation within `radius_cells` cells.

    The local ground estimate is a morphological erosion of the elevation layer over a square
    window of side 2 * radius_cells + 1; NaN (unknown) cells are ignored and stay NaN.
    """
    elevation = np.ascontiguousarray(elevation, dtype=np.float32)
    out = np.empty_like(elevation)
    k.height_above_ground(elevation, int(radius_cells), out)
    return out


def nature_cost(layers: MapLayers, config: GridMapConfig) -> F32:
    """C_n of `layers` as (3, H, W) float32 in [0, 1] (see `GridMap.nature_cost`)."""
    h, w = layers.spec.shape
    out = np.empty((3, h, w), np.float32)
    plane = config.cn == "planefit"
    k.nature_cost(
        layers.height,
        layers.surface_slope if plane else layers.slope,
        layers.surface_roughness if plane else layers.roughness,
        1.0 / config.h_max_m,
        1.0 / config.slope_max_rad,
        1.0 / config.r_max_m,
        out,
    )
    return out


def constraint_mask(layers: MapLayers, config: GridMapConfig) -> npt.NDArray[np.bool_]:
    """(H, W) bool lethal mask of `config.constraint`'s rule.

    "height": `height_rule`. "evidence" (default): the cells of the height rule that the rays,
    the ranges and the robot do not clear. A tall cell is lethal only if
    - it is not permeable: over the cells within `permeable_radius_m` (about a tuft of
      foliage), the rays passing their columns below their tops are none, or less than
      `permeable_fraction` of their rays (passes / (passes + returns)): foliage lets rays
      through to what lies behind and under it, a rock stops every one;
    - it is confirmed: `confirm_min_returns` returns from within `confirm_range_m`, or returns
      in `confirm_min_scans` scans (one far return of a sparse LiDAR is weak evidence);
    - the robot's body has not driven over it, or `traversed_min_returns` near returns came
      since it did (strong new evidence).
    """
    if config.constraint == "height":
        return height_rule(layers, config)
    # one pass, permeability judged at the tall cells only (`_kernels.evidence_mask`): the
    # same mask as the height rule & ~permeable & confirmed & ~cleared over the whole map
    out = np.empty(layers.spec.shape, np.bool_)
    k.evidence_mask(
        np.ascontiguousarray(layers.known), np.ascontiguousarray(layers.height),
        np.ascontiguousarray(layers.count), np.ascontiguousarray(layers.roughness),
        np.ascontiguousarray(layers.slope), np.ascontiguousarray(layers.pass_through),
        np.ascontiguousarray(layers.near_returns), np.ascontiguousarray(layers.scans),
        np.ascontiguousarray(layers.traversed), float(config.lethal_height_m),
        float(config.solid_min_points) if config.solid_min_points > 1 else -math.inf,
        float(config.solid_max_roughness_m), float(config.solid_max_slope_rad),
        config.permeable_radius_cells, float(config.permeable_fraction),
        float(config.confirm_min_returns), float(config.confirm_min_scans),
        float(config.traversed_min_returns), out,
    )  # fmt: skip
    return out


def box_sum(layer: np.ndarray, radius_cells: int) -> np.ndarray:
    """(H, W) float64: the sum of `layer` over the (2r+1)² window around each cell (cells
    beyond the edge count 0; NaN counts 0). Summed area table: O(1) a cell."""
    a = np.nan_to_num(np.asarray(layer, dtype=np.float64), nan=0.0)
    r = int(radius_cells)
    if r <= 0:
        return a
    h, w = a.shape
    sat = np.zeros((h + 1, w + 1))
    np.cumsum(np.cumsum(a, axis=0), axis=1, out=sat[1:, 1:])
    i0 = np.clip(np.arange(h) - r, 0, h)
    i1 = np.clip(np.arange(h) + r + 1, 0, h)
    j0 = np.clip(np.arange(w) - r, 0, w)
    j1 = np.clip(np.arange(w) + r + 1, 0, w)
    return sat[i1][:, j1] - sat[i0][:, j1] - sat[i1][:, j0] + sat[i0][:, j0]


def height_rule(layers: MapLayers, config: GridMapConfig) -> npt.NDArray[np.bool_]:
    """(H, W) bool: known cells higher than `lethal_height_m` above local ground that
    look solid (see `GridMapConfig.solid_max_roughness_m` and `solid_max_slope_rad`).

    The paper marks every tall cell; in grass and bushes that blocks most of a vegetated map
    although the robot drives through them. A cell whose returns scatter in height (a canopy) is
    not lethal; its feel is the cost model's to learn. A cell with fewer than
    `solid_min_points` returns is not judged yet (not lethal; C_n and the model cost it). A cell
    without a fitted normal passes the slope test: unseen shape is treated as solid.
    """
    with np.errstate(invalid="ignore"):
        tall = layers.known & (layers.height > config.lethal_height_m)
        if config.solid_min_points > 1:
            tall &= layers.count >= config.solid_min_points
        if math.isfinite(config.solid_max_roughness_m):
            tall &= ~(layers.roughness > config.solid_max_roughness_m)
        if math.isfinite(config.solid_max_slope_rad):
            tall &= ~(layers.slope > config.solid_max_slope_rad)
        return tall
