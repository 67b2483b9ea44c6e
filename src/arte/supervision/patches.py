"""C_n patches under the wheels (paper Sec. IV-B) and the map history they are cut from.

The N x N x 3 patch of a sample is a mosaic of four N/2 x N/2 x 3 wheel patches, each cut from
the C_n map around one wheel's contact point and placed by wheel position:

    rows 0 .. N/2-1:  front-left | front-right
    rows N/2 .. N-1:  rear-left  | rear-right

Each wheel patch is cut axis-aligned from the map (the C_n channels are rotation-invariant
scalars, so only the quadrant order follows the robot). The costmap evaluates the model on
contiguous N x N windows of the map, whose quadrants play the four wheels.

A patch must show the ground as the LiDAR saw it *before* the robot got there (when the robot
stands on a place, the place is in its blind spot, and its own body may be in the scan). So
`MapHistory` keeps snapshots of C_n taken along the drive, and a patch is cut from the newest
snapshot taken while the robot was at least `lookback_m` away from the patch.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.errors import InputError
from arte.core.types import F32, F64, GridSpec


@dataclass(frozen=True, slots=True)
class MapSnapshot:
    """C_n as it was at one instant.

    Attributes:
        cn: (3, H, W) float32 nature cost.
        known: (H, W) bool, cells with data.
        spec: grid geometry of the arrays.
        robot_xy: where the robot was, world (x, y), metres.
        stamp_s: when, seconds.
    """

    cn: F32
    known: npt.NDArray[np.bool_]
    spec: GridSpec
    robot_xy: tuple[float, float]
    stamp_s: float


def cut_wheel_patch(
    cn: F32,
    known: npt.NDArray[np.bool_],
    spec: GridSpec,
    wheel_xy: F64,
    patch_cells: int = 10,
) -> tuple[F32, float]:
    """The (3, N, N) mosaic of four wheel patches and the fraction of its cells that are known.

    Args:
        cn: (3, H, W) nature cost.
        known: (H, W) bool.
        spec: geometry of cn.
        wheel_xy: (4, 2) wheel contact points (front-left, front-right, rear-left, rear-right).
        patch_cells: N (even); each wheel patch is N/2 cells square, centred on its wheel.

    Cells outside the map or unknown are 0 in the patch and count as unknown.
    """
    if patch_cells < 2 or patch_cells % 2:
        raise InputError(f"patch_cells must be an even number >= 2, got {patch_cells}")
    w_xy = np.asarray(wheel_xy, dtype=np.float64)
    if w_xy.shape != (4, 2):
        raise InputError(f"wheel_xy must have shape (4, 2), got {w_xy.shape}")
    half = patch_cells // 2
    lo = half // 2  # cells before the centre cell (2 for a 5-cell patch)
    out = np.zeros((3, patch_cells, patch_cells), np.float32)
    seen = 0
    h, w = spec.shape
    rc = spec.world_to_index(w_xy)
    for q in range(4):
        r0 = int(rc[q, 0]) - lo
        c0 = int(rc[q, 1]) - lo
        rs0, rs1 = max(r0, 0), min(r0 + half, h)
        cs0, cs1 = max(c0, 0), min(c0 + half, w)
        if rs0 >= rs1 or cs0 >= cs1:
            continue
        pr, pc = (q // 2) * half, (q % 2) * half
        sub_known = known[rs0:rs1, cs0:cs1]
        dst = out[:, pr + rs0 - r0 : pr + rs1 - r0, pc + cs0 - c0 : pc + cs1 - c0]
        dst[:] = cn[:, rs0:rs1, cs0:cs1] * sub_known
        seen += int(sub_known.sum())
    return out, seen / float(patch_cells * patch_cells)


class MapHistory:
    """Snapshots of C_n along the drive, to cut patches from the map as it was before.

    Two rings share the snapshots: a dense one (a snapshot every `spacing_m` of travel, the
    newest `keep`) for the sample's own patch, cut just before the wheels arrive, and a sparse
    one (every `far_spacing_m`, the newest `far_keep`) reaching further back, for the views of
    the same place seen from range (`lookup_range`). A snapshot in both is stored once.

    Args:
        spacing_m: a new snapshot is kept when the robot has moved this far since the last one.
        keep: snapshots kept (the oldest is forgotten); with the defaults, 6 m of drive, 12 MB
            for a 400 x 400 map.
        far_spacing_m: spacing of the sparse ring (0: no sparse ring).
        far_keep: snapshots of the sparse ring (with 1 m and 12: 12 m of drive, 25 MB more for
            a 400 x 400 map).
    """

    def __init__(
        self, spacing_m: float = 0.25, keep: int = 24, far_spacing_m: float = 0.0, far_keep: int = 0
    ) -> None:
        if spacing_m < 0 or keep < 1 or far_spacing_m < 0 or far_keep < 0:
            raise InputError(
                f"MapHistory needs spacing_m >= 0, keep >= 1, far_spacing_m >= 0 and far_keep "
                f">= 0, got {spacing_m}, {keep}, {far_spacing_m}, {far_keep}"
            )
        self.spacing_m = spacing_m
        self.far_spacing_m = far_spacing_m
        self._snaps: deque[MapSnapshot] = deque(maxlen=keep)
        self._far: deque[MapSnapshot] = deque(maxlen=far_keep if far_spacing_m > 0 else 0)

    def __len__(self) -> int:
        """Distinct snapshots held."""
        return len({id(s) for s in (*self._snaps, *self._far)})

    @staticmethod
    def _moved(ring: deque[MapSnapshot], robot_xy: tuple[float, float], spacing_m: float) -> bool:
        if not ring:
            return True
        last = ring[-1].robot_xy
        return math.hypot(robot_xy[0] - last[0], robot_xy[1] - last[1]) >= spacing_m

    def _wants_far(self, robot_xy: tuple[float, float]) -> bool:
        return self._far.maxlen != 0 and self._moved(self._far, robot_xy, self.far_spacing_m)

    def wants(self, robot_xy: tuple[float, float]) -> bool:
        """Whether a snapshot at `robot_xy` would be kept (the robot moved far enough)."""
        return self._moved(self._snaps, robot_xy, self.spacing_m) or self._wants_far(robot_xy)

    def add(self, snapshot: MapSnapshot) -> bool:
        """Keep `snapshot` if the robot moved `spacing_m` since the last one (or
        `far_spacing_m` since the sparse ring's last); returns whether kept."""
        kept = False
        if self._wants_far(snapshot.robot_xy):
            self._far.append(snapshot)
            kept = True
        if self._moved(self._snaps, snapshot.robot_xy, self.spacing_m):
            self._snaps.append(snapshot)
            kept = True
        return kept

    def lookup(
        self, center_xy: tuple[float, float], lookback_m: float, stamp_s: float | None = None
    ) -> MapSnapshot | None:
        """The newest snapshot of the dense ring taken with the robot >= `lookback_m` from
        `center_xy` (and, if `stamp_s` is given, not after it); None if there is none."""
        for snap in reversed(self._snaps):
            if stamp_s is not None and snap.stamp_s > stamp_s:
                continue
            d = math.hypot(snap.robot_xy[0] - center_xy[0], snap.robot_xy[1] - center_xy[1])
            if d >= lookback_m:
                return snap
        return None

    def lookup_range(
        self,
        center_xy: tuple[float, float],
        near_m: float,
        far_m: float,
        stamp_s: float | None = None,
    ) -> MapSnapshot | None:
        """The newest snapshot of either ring taken with the robot between `near_m`
        (inclusive) and `far_m` (exclusive) from `center_xy`, and not after `stamp_s` if given:
        the place as the LiDAR had seen it from that range. None if there is none."""
        best: MapSnapshot | None = None
        for ring in (self._snaps, self._far):
            for snap in reversed(ring):
                if stamp_s is not None and snap.stamp_s > stamp_s:
                    continue
                if best is not None and snap.stamp_s <= best.stamp_s:
                    break  # the ring is in time order: nothing newer follows
                d = math.hypot(snap.robot_xy[0] - center_xy[0], snap.robot_xy[1] - center_xy[1])
                if near_m <= d < far_m:
                    best = snap
                    break
        return best
