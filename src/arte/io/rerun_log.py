"""Rerun logs (`.rrd`) of a run: scans, costmaps, the trajectory and scalars on one timeline.

`RerunLog` writes one recording file that the Rerun viewer opens (`rerun FILE.rrd`, on a
machine with a screen); `read_rrd` reads one back (rows per entity, from the file itself).
Rerun is optional (the `viz` extra): it is imported when a log is opened, and its absence is a
`DependencyError` that says what to install.

Entity paths (everything under "world" is in the odometry frame, ENU, z up):

- "world": the view coordinates (right-handed, z up), static.
- "world/points": `rr.Points3D`, a scan as ARTE placed it in the odometry frame, coloured by
  height (viridis over the scan's z range).
- "world/costmap": `rr.GridMap`, the cost layer as an RGBA image laid flat in the odometry
  frame (one texel per cell, lower-left corner at the grid's origin, height `z_m`): viridis
  over cost 0..1 (dark purple easiest, yellow hardest), lethal cells red, unknown cells a faint
  translucent grey.
- "world/uncertainty": `rr.GridMap`, the uncertainty layer the same way (magma over 0..1,
  black certain, pale yellow uncertain; unknown grey), 2 cm below the cost layer: hide
  "world/costmap" in the viewer to see it.
- "world/robot": `rr.Transform3D` of the base in the odometry frame, with its axes
  (`rr.TransformAxes3D`, 0.5 m).
- "world/trajectory": `rr.LineStrips3D`, the positions so far (logged at most every
  `trajectory_period_s` of stamps, and once more on `close`; at most `max_trajectory_points`
  points, halved by keeping every second point when full: the start and the newest position
  always in it).
- "world/plan": `rr.LineStrips3D`, a planned path (cleared when the path is empty).
- "scalars/<name>": `rr.Scalars`, one value per call (losses, speeds).

Time: every row is on the duration timeline "sim_time" (seconds of the run's clock); the
wall-clock timelines Rerun adds by default are off, so the same run gives the same rows.

A log is written under a temporary name beside the target (`.NAME.<pid>.<token>.tmp`, the
project's atomic-write naming, so a later log removes those of writers that died) and renamed
onto the target by `close()` (the context manager closes on any exit: the log of a run that
failed is complete up to its failure). One `RerunLog` owns its own `rr.RecordingStream`, never
Rerun's global recording, so two logs can be open at once; a log is used from one thread (Rerun
keeps the current time per thread).
"""

from __future__ import annotations

import math
import os
import re
import secrets
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import DependencyError, InputError
from arte.core.io import clean_stale_temps
from arte.core.types import FIXED_FRAMES, PointCloud, Pose

TIMELINE = "sim_time"
"""The one timeline of a log: a duration in seconds."""

_INSTALL = "pip install rerun-sdk (or make, which installs the viz extra)"

# 9 evenly spaced samples of matplotlib's colormaps, interpolated linearly (numpy only here)
_VIRIDIS = np.array(
    [(68, 1, 84), (71, 45, 123), (59, 82, 139), (44, 114, 142), (33, 145, 140),
     (40, 174, 128), (94, 201, 98), (173, 220, 48), (253, 231, 37)],
    np.float32,
)  # fmt: skip
_MAGMA = np.array(
    [(0, 0, 4), (29, 17, 71), (81, 18, 124), (131, 38, 129), (183, 55, 121),
     (231, 82, 99), (252, 137, 97), (254, 196, 136), (252, 253, 191)],
    np.float32,
)  # fmt: skip
LETHAL_RGBA = (230, 20, 20, 255)
"""Colour of lethal cells in "world/costmap"."""
UNKNOWN_RGBA = (128, 128, 128, 40)
"""Colour of unknown cells in both grid layers (faint translucent grey)."""

_NAME = re.compile(r"[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*")
_UNCERTAINTY_BELOW_M = 0.02


def _rerun() -> Any:
    """The `rerun` module, or a DependencyError saying what to install."""
    try:
        import rerun as rr
        import rerun.chunk
    except ImportError as exc:
        raise DependencyError(f"Rerun logs need rerun-sdk >= 0.46 ({exc}): {_INSTALL}") from None
    if not (hasattr(rr, "GridMap") and hasattr(rerun.chunk, "RrdReader")):
        version = getattr(rr, "__version__", "?")
        raise DependencyError(
            f"Rerun logs need rerun-sdk >= 0.46, found {version}: {_INSTALL} --upgrade"
        )
    return rr


def _colormap(values: npt.NDArray[np.floating], anchors: npt.NDArray[np.float32]) -> np.ndarray:
    """(..., 3) uint8 colours of `values` in [0, 1] along the colormap `anchors` (K, 3)."""
    v = np.clip(np.asarray(values, np.float32), 0.0, 1.0) * (len(anchors) - 1)
    lo = np.minimum(v.astype(np.int64), len(anchors) - 2)
    frac = (v - lo)[..., None]
    rgb = anchors[lo] * (1.0 - frac) + anchors[lo + 1] * frac
    return np.rint(rgb).astype(np.uint8)


def costmap_rgba(costmap: Costmap, layer: str = "cost") -> npt.NDArray[np.uint8]:
    """(H, W, 4) uint8 colours of a costmap layer, in the costmap's own row order (row 0 at
    `spec.origin_xy`, rows along +y).

    "cost": viridis over 0..1, lethal cells `LETHAL_RGBA`, unknown `UNKNOWN_RGBA` (lethal wins,
    as in `Costmap.to_occupancy`). "uncertainty": magma over 0..1, unknown `UNKNOWN_RGBA`.
    """
    if layer == "cost":
        values, anchors = costmap.cost, _VIRIDIS
    elif layer == "uncertainty":
        values, anchors = costmap.uncertainty, _MAGMA
    else:
        raise InputError(f"layer must be 'cost' or 'uncertainty', got {layer!r}")
    h, w = costmap.spec.shape
    out = np.empty((h, w, 4), np.uint8)
    out[..., :3] = _colormap(values, anchors)
    out[..., 3] = 255
    out[costmap.unknown] = UNKNOWN_RGBA
    if layer == "cost":
        out[costmap.lethal] = LETHAL_RGBA
    return out


def _stamp(stamp_s: object, what: str) -> float:
    try:
        t = float(stamp_s)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{what}: stamp_s must be a number, got {stamp_s!r}") from None
    if not math.isfinite(t):
        raise InputError(f"{what}: stamp_s must be finite, got {stamp_s!r}")
    return t


def _check_target(path: str | os.PathLike[str]) -> Path:
    """The target of a log, checked before anything is written: InputError otherwise."""
    target = Path(path)
    if target.suffix != ".rrd":
        raise InputError(f"Rerun log {target}: the file name must end in .rrd")
    if target.is_dir():
        raise InputError(f"Rerun log {target}: is a folder, a file name is needed")
    parent = target.parent
    if not parent.is_dir():
        raise InputError(f"Rerun log {target}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"Rerun log {target}: the folder {parent} is not writable")
    return target


class RerunLog:
    """One Rerun recording written to an `.rrd` file (see the module docstring for the entity
    paths, the colours and the timeline).

    Args:
        path: the `.rrd` file to write; its folder must exist and be writable (InputError
            otherwise, before anything is written). An existing file is replaced on `close`.
        application_id: Rerun's application id (the viewer groups recordings by it).
        recording_id: Rerun's recording id; None: a fresh random one.
        trajectory_period_s: "world/trajectory" is logged when the pose stamps have advanced
            this much since it was last logged (each log carries every point kept: logging it
            every pose would grow the file with the square of the run's length).
        max_trajectory_points: points kept in the trajectory (>= 2); when full, every second
            point is dropped (the first kept).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        application_id: str = "arte",
        recording_id: str | None = None,
        *,
        trajectory_period_s: float = 1.0,
        max_trajectory_points: int = 20_000,
    ) -> None:
        target = _check_target(path)
        if not (math.isfinite(trajectory_period_s) and trajectory_period_s >= 0):
            raise InputError(f"trajectory_period_s must be >= 0, got {trajectory_period_s!r}")
        if not (isinstance(max_trajectory_points, int) and max_trajectory_points >= 2):
            raise InputError(
                f"max_trajectory_points must be an int >= 2, got {max_trajectory_points!r}"
            )
        if not application_id:
            raise InputError("application_id must be a non-empty string")
        rr = _rerun()
        self._rr = rr
        self._target = target
        self._traj_period_s = float(trajectory_period_s)
        self._traj = np.empty((max_trajectory_points, 3), np.float64)
        self._traj_n = 0
        self._traj_logged_s: float | None = None  # stamp of the last trajectory log
        self._traj_dirty = False
        self._last_pose_s = 0.0
        self._closed = False
        self._costmap_logged_s = -math.inf
        clean_stale_temps(target)
        self._tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        rec = rr.RecordingStream(application_id, recording_id=recording_id)
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        try:
            rec.save(str(self._tmp))
        except Exception as exc:
            self._tmp.unlink(missing_ok=True)
            raise InputError(f"Rerun log {target}: cannot write ({exc})") from None
        self._rec = rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    @property
    def path(self) -> Path:
        """The target file (written by `close`)."""
        return self._target

    @property
    def closed(self) -> bool:
        """Whether `close` has run."""
        return self._closed

    def _at(self, stamp_s: object, what: str) -> float:
        if self._closed:
            raise InputError(f"Rerun log {self._target}: {what} after close()")
        t = _stamp(stamp_s, what)
        self._rec.set_time(TIMELINE, duration=t)
        return t

    def cycle(
        self,
        stamp_s: float,
        pose: Pose | None = None,
        scan: PointCloud | None = None,
        costmap: Costmap | None = None,
        costmap_period_s: float = 1.0,
    ) -> None:
        """One loop cycle: the latest pose, the scan as placed (odom frame), and the costmap
        (with its uncertainty) if at least `costmap_period_s` of stamp time has passed since
        the last one logged (a costmap is large; the loop refreshes it at the scan rate)."""
        if pose is not None:
            self.pose(pose)
        if scan is not None:
            self.points(scan, stamp_s)
        if costmap is not None and stamp_s - self._costmap_logged_s >= costmap_period_s:
            self.costmap(costmap, stamp_s)
            self._costmap_logged_s = stamp_s

    def points(self, cloud: PointCloud, stamp_s: float | None = None) -> None:
        """Log a scan under "world/points" at `stamp_s` (default the cloud's stamp).

        The cloud must be in a fixed frame ("odom", "world" or "map": what ARTE's map is built
        in); non-finite points are dropped."""
        if not isinstance(cloud, PointCloud):
            raise InputError(f"points needs a PointCloud, got {type(cloud).__name__}")
        if cloud.frame not in FIXED_FRAMES:
            raise InputError(
                f"points: the cloud must be in a fixed frame {FIXED_FRAMES}, got {cloud.frame!r}"
            )
        self._at(cloud.stamp_s if stamp_s is None else stamp_s, "points")
        pts = cloud.points[np.isfinite(cloud.points).all(axis=1)]
        if len(pts):
            z = pts[:, 2]
            lo, hi = float(z.min()), float(z.max())
            colors = _colormap((z - lo) / max(hi - lo, 1e-6), _VIRIDIS)
        else:
            colors = np.zeros((0, 3), np.uint8)
        self._rec.log("world/points", self._rr.Points3D(pts, colors=colors, radii=0.02))

    def costmap(self, costmap: Costmap, stamp_s: float, z_m: float = 0.0) -> None:
        """Log the cost layer under "world/costmap" and the uncertainty layer under
        "world/uncertainty", laid flat at height `z_m` in the odometry frame."""
        if not isinstance(costmap, Costmap):
            raise InputError(f"costmap needs a Costmap, got {type(costmap).__name__}")
        if not math.isfinite(z_m):
            raise InputError(f"costmap: z_m must be finite, got {z_m!r}")
        self._at(stamp_s, "costmap")
        rr = self._rr
        spec = costmap.spec
        h, w = spec.shape
        fmt = rr.components.ImageFormat(
            width=w, height=h, color_model="RGBA", channel_datatype="U8"
        )
        x0, y0 = spec.origin_xy
        for entity, layer, z in (
            ("world/costmap", "cost", z_m),
            ("world/uncertainty", "uncertainty", z_m - _UNCERTAINTY_BELOW_M),
        ):
            # the viewer draws an image's first row at the top (largest y): flip the rows so
            # that row 0 (the grid's origin) lies at the lower-left corner
            rgba = np.ascontiguousarray(np.flipud(costmap_rgba(costmap, layer)))
            self._rec.log(
                entity,
                rr.GridMap(
                    data=rgba.tobytes(),
                    format=fmt,
                    cell_size=float(spec.resolution_m),
                    translation=[x0, y0, z],
                ),
            )

    def pose(self, pose: Pose, stamp_s: float | None = None) -> None:
        """Log the base pose as "world/robot" at `stamp_s` (default the pose's stamp) and add
        its position to "world/trajectory"."""
        if not isinstance(pose, Pose):
            raise InputError(f"pose needs a Pose, got {type(pose).__name__}")
        t = self._at(pose.stamp_s if stamp_s is None else stamp_s, "pose")
        rr = self._rr
        w, x, y, z = pose.orientation
        self._rec.log(
            "world/robot",
            rr.Transform3D(translation=pose.position, quaternion=rr.Quaternion(xyzw=[x, y, z, w])),
            rr.TransformAxes3D(0.5),
        )
        cap = self._traj.shape[0]
        if self._traj_n == cap:  # halve: every second point, the first (the start) kept
            keep = self._traj[::2].copy()
            self._traj[: len(keep)] = keep
            self._traj_n = len(keep)
        self._traj[self._traj_n] = pose.position
        self._traj_n += 1
        self._traj_dirty = True
        self._last_pose_s = t
        if self._traj_logged_s is None or t - self._traj_logged_s >= self._traj_period_s:
            self._log_trajectory(t)

    def _log_trajectory(self, t: float) -> None:
        self._rec.log(
            "world/trajectory",
            self._rr.LineStrips3D([self._traj[: self._traj_n]], radii=0.03, colors=[(220, 30, 60)]),
        )
        self._traj_logged_s = t
        self._traj_dirty = False

    def plan(self, path_xy: npt.ArrayLike, stamp_s: float, z_m: float = 0.0) -> None:
        """Log a planned path ((N, 2) x, y at height `z_m`, or (N, 3)) as "world/plan"; a path
        of fewer than 2 points clears it."""
        pts = np.asarray(path_xy, np.float64)
        if pts.size == 0:
            pts = pts.reshape(0, 2)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.isfinite(pts).all():
            raise InputError(f"plan needs a finite (N, 2) or (N, 3) path, got shape {pts.shape}")
        self._at(stamp_s, "plan")
        rr = self._rr
        if len(pts) < 2:
            self._rec.log("world/plan", rr.Clear(recursive=False))
            return
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), z_m)])
        self._rec.log("world/plan", rr.LineStrips3D([pts], radii=0.02, colors=[(40, 200, 255)]))

    def scalar(self, name: str, value: float, stamp_s: float) -> None:
        """Log one value under "scalars/<name>" (`name` like "loss" or "cmd/v_mps")."""
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise InputError(
                f"scalar name must be letters, digits, '_', '.', '-' parts joined by '/', got {name!r}"
            )
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(f"scalar {name}: value must be a number, got {value!r}") from None
        self._at(stamp_s, f"scalar {name}")
        self._rec.log(f"scalars/{name}", self._rr.Scalars(v))

    def close(self) -> Path:
        """Log the trajectory's last points, flush and rename the file onto its target;
        returns the target. A second call does nothing."""
        if self._closed:
            return self._target
        self._closed = True
        try:
            if self._traj_dirty:
                self._rec.set_time(TIMELINE, duration=self._last_pose_s)
                self._log_trajectory(self._last_pose_s)
            self._rec.flush()
            self._rec.disconnect()
            os.replace(self._tmp, self._target)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        return self._target

    def __enter__(self) -> RerunLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def read_rrd(path: str | os.PathLike[str]) -> dict[str, int]:
    """The number of rows per entity path in an `.rrd` file (static rows included; paths as
    logged, without Rerun's leading "/"; Rerun's own "__properties" among them), read back from
    the file with Rerun's chunk reader."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such Rerun log")
    _rerun()
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    try:
        for chunk in RrdReader(str(p)).stream():
            key = str(chunk.entity_path).lstrip("/")
            counts[key] = counts.get(key, 0) + int(chunk.num_rows)
    except Exception as exc:
        raise InputError(f"{p}: not a readable Rerun log ({type(exc).__name__}: {exc})") from None
    return counts
