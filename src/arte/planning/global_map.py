"""The global costmap: a world-sized grid that keeps what the rolling local costmap has seen.

ARTE's costmap covers the local map (20 m around the robot, 0.25 m cells); a route spans 36 m
and more. `GlobalCostmap` is a fixed grid in the odometry frame (default 0.1 m cells, 60 m
square around where the robot started) into which every new local costmap is fused:

- **the best-observed value wins where the local costmap knows**: a cell covered by a known
  local cell takes its cost and uncertainty when that cell's footprint is observed at least as
  well as the best view of it so far, less `observed_tolerance` (the local costmap's
  `observed` layer: the share of the footprint's wheel patches the map had seen); among views
  as good as the best, the latest wins, so the global map follows the model as it learns (the
  local costmap is recomputed by the newest model every cycle). A worse view changes nothing:
  the local map is 20 m across and scrolls with the robot, so a cell near its edge has part
  of its footprint outside it, and its last value before it leaves the map (about 10 m
  behind the robot) was an empty-patch guess that "latest wins" kept for good (issue 29: env1's
  road, 0.49 there against 0.68 when first seen close). The lethal flag follows the latest
  known local cell whatever its view (the constraint map clears and fills as the robot sees);
  cells the robot has left keep the value of their best view;
- a local cell that is unknown changes nothing, except that a lethal one still marks its
  cells lethal (an obstacle seen but not yet scored);
- a cell never covered stays unknown: the planner prices it (`PlannerConfig`'s unknown rule)
  or refuses it;
- a cell the robot's body has stood on (`clear_footprint`, the recovery's first action) is
  traversable: it is never lethal again, whatever later local costmaps say (standing there is
  stronger evidence than a return seen from afar);
- a cell the robot could not drive into (`block_ahead`: the strip before its front when it
  stalled, commanded and not moving) is lethal whatever later local costmaps say (the wheels
  are stronger evidence than the LiDAR: mud, a root, a stone under grass), until the body
  stands on it.

Each fuse is nearest-cell resampling along the two axes (the grids are axis-aligned): index
arithmetic only, about a millisecond for a 20 m local map at 0.1 m. `changed` gives the cells a
fuse altered, for a planner that re-costs only what changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.limits import MAX_LENGTH_M, MAX_MEMORY_BYTES, check_memory, check_number
from arte.core.types import GridSpec

GLOBAL_BYTES_PER_CELL = 4 + 4 + 4 + 4 * 1 + 2 * 8
"""Memory of one global map cell: cost, uncertainty and best view (float32), four bool layers,
and the planner's cost field over it (cost and integrand, float64)."""


@dataclass(frozen=True, slots=True)
class GlobalMapConfig:
    """Geometry of the global costmap.

    Attributes:
        resolution_m: cell side (0.1 m: the planner's resolution; finer than the local
            costmap's 0.25 m so that lethal cells and paths are not coarsened twice).
        size_m: side of the square grid (60 m: the longest route, 36 m, with its margins).
        observed_tolerance: a local cell's cost replaces the global one when its footprint's
            observed share is at least the best so far minus this (0.05: five points of
            noise in the share; a footprint leaving the local map loses more).

    Limits (docs/settings.md): size_m at most 10 km, resolution_m at most 100 m, and its
    layers plus the planner's float64 cost field (`GLOBAL_BYTES_PER_CELL` a cell) within
    4 GiB (11,585 cells a side: 1158 m at 0.1 m).
    """

    resolution_m: float = 0.1
    size_m: float = 60.0
    observed_tolerance: float = 0.05

    def __post_init__(self) -> None:
        check_number("GlobalMapConfig", "observed_tolerance", self.observed_tolerance, lo=0,
                     hi=1.0)  # fmt: skip
        for name in ("resolution_m", "size_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"GlobalMapConfig.{name} must be a finite length > 0, got {v!r}")
        if self.size_m / self.resolution_m < 2:
            raise ConfigError(
                f"GlobalMapConfig: size_m {self.size_m} is less than two cells of "
                f"{self.resolution_m} m"
            )
        n = self.size_m / self.resolution_m
        most = math.isqrt(MAX_MEMORY_BYTES // GLOBAL_BYTES_PER_CELL)
        check_memory(
            "GlobalMapConfig",
            "size_m",
            self.size_m,
            n * n * GLOBAL_BYTES_PER_CELL,
            f"the global costmap and its cost field ({n:.0f} x {n:.0f} cells at resolution_m="
            f"{self.resolution_m:g})",
            hint=f"max {most * self.resolution_m:.4g} m at {self.resolution_m:g} m",
        )
        check_number("GlobalMapConfig", "size_m", self.size_m, lo=0, lo_open=True, hi=MAX_LENGTH_M)
        check_number("GlobalMapConfig", "resolution_m", self.resolution_m, lo=0, lo_open=True,
                     hi=100.0)  # fmt: skip


def _axis_index(
    g_origin: float, g_res: float, g_n: int, l_origin: float, l_res: float, l_n: int
) -> tuple[int, int, npt.NDArray[np.int64]]:
    """The global cells [lo, hi) whose centres fall in the local grid along one axis, and the
    local index of each (nearest cell: the one containing the centre)."""
    lo = max(0, math.ceil((l_origin - g_origin) / g_res - 0.5 - 1e-9))
    hi = min(g_n, math.floor((l_origin + l_n * l_res - g_origin) / g_res - 0.5 + 1e-9) + 1)
    if hi <= lo:
        return 0, 0, np.zeros(0, np.int64)
    centres = g_origin + (np.arange(lo, hi) + 0.5) * g_res
    idx = np.clip(np.floor((centres - l_origin) / l_res).astype(np.int64), 0, l_n - 1)
    return lo, hi, idx


class GlobalCostmap:
    """A world-sized costmap fused from local ones (see the module docstring).

    Attributes:
        spec: the grid (odometry frame).
        fuses: how many local costmaps were fused.
        changed: (H, W) bool, the cells the last `fuse` altered.
    """

    def __init__(
        self, config: GlobalMapConfig | None = None, center_xy: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        self.config = config or GlobalMapConfig()
        if not all(math.isfinite(v) for v in center_xy):
            raise InputError(f"the global map's centre must be finite, got {center_xy!r}")
        self.spec = GridSpec.centered(center_xy, self.config.size_m, self.config.resolution_m)
        h, w = self.spec.shape
        self._cost = np.zeros((h, w), np.float32)
        self._unc = np.ones((h, w), np.float32)
        self._observed = np.zeros((h, w), np.float32)
        self._lethal = np.zeros((h, w), np.bool_)
        self._unknown = np.ones((h, w), np.bool_)
        self._traversed = np.zeros((h, w), np.bool_)
        self._blocked = np.zeros((h, w), np.bool_)
        self.changed = np.zeros((h, w), np.bool_)
        self.fuses = 0

    def fuse(self, local: Costmap) -> int:
        """Fuse one local costmap (same frame); returns the number of cells it changed."""
        if not isinstance(local, Costmap):
            raise InputError(f"fuse takes a Costmap, got {type(local).__name__}")
        g, ls = self.spec, local.spec
        r0, r1, ri = _axis_index(g.origin_xy[1], g.resolution_m, g.shape[0],
                                 ls.origin_xy[1], ls.resolution_m, ls.shape[0])  # fmt: skip
        c0, c1, ci = _axis_index(g.origin_xy[0], g.resolution_m, g.shape[1],
                                 ls.origin_xy[0], ls.resolution_m, ls.shape[1])  # fmt: skip
        self.changed[:] = False
        self.fuses += 1
        if r1 <= r0 or c1 <= c0:
            return 0
        pick = np.ix_(ri, ci)
        known = ~local.unknown[pick]
        lethal = local.lethal[pick]
        win = np.s_[r0:r1, c0:c1]
        cost, unc = local.cost[pick], local.uncertainty[pick]
        seen = np.ones(known.shape, np.float32) if local.observed is None else local.observed[pick]
        old_cost, old_unc = self._cost[win], self._unc[win]
        old_lethal, old_unknown = self._lethal[win], self._unknown[win]
        best = self._observed[win]
        better = known & (seen >= best - self.config.observed_tolerance)
        write = known | lethal
        new_lethal = (np.where(known, lethal, old_lethal | lethal) & ~self._traversed[win]) | (
            self._blocked[win]
        )
        new_cost = np.where(better, cost, old_cost)
        new_unc = np.where(better, unc, old_unc)
        new_unknown = old_unknown & ~known
        self._observed[win] = np.where(known, np.maximum(best, seen), best)
        diff = write & (
            (new_cost != old_cost)
            | (new_unc != old_unc)
            | (new_lethal != old_lethal)
            | (new_unknown != old_unknown)
        )
        self._cost[win], self._unc[win] = new_cost, new_unc
        self._lethal[win], self._unknown[win] = new_lethal, new_unknown
        self.changed[win] = diff
        return int(diff.sum())

    def _strip(
        self,
        what: str,
        xy: tuple[float, float],
        yaw_rad: float,
        along_m: tuple[float, float],
        width_m: float,
    ) -> tuple[tuple[slice, slice], npt.NDArray[np.bool_]] | None:
        """The cells of a strip in the robot's frame at `xy`, heading `yaw_rad`: `along_m` =
        (from, to) ahead of `xy` and `width_m` across, grown by half a cell; (window, mask in
        it), None if it misses the grid. `self.changed` is reset."""
        vals = (*xy, yaw_rad, *along_m, width_m)
        if not all(math.isfinite(v) for v in vals) or along_m[1] <= along_m[0] or width_m <= 0:
            raise InputError(f"{what} needs a finite pose and size > 0, got {vals!r}")
        spec = self.spec
        res = spec.resolution_m
        reach = math.hypot(max(abs(along_m[0]), abs(along_m[1])), 0.5 * width_m) + res
        x0, y0 = spec.origin_xy
        h, w = spec.shape
        c0 = max(0, math.floor((xy[0] - reach - x0) / res))
        c1 = min(w, math.ceil((xy[0] + reach - x0) / res) + 1)
        r0 = max(0, math.floor((xy[1] - reach - y0) / res))
        r1 = min(h, math.ceil((xy[1] + reach - y0) / res) + 1)
        self.changed[:] = False
        if c1 <= c0 or r1 <= r0:
            return None
        cx = x0 + (np.arange(c0, c1) + 0.5) * res - xy[0]
        cy = y0 + (np.arange(r0, r1) + 0.5) * res - xy[1]
        gx, gy = np.meshgrid(cx, cy)
        ca, sa = math.cos(yaw_rad), math.sin(yaw_rad)
        along, across = ca * gx + sa * gy, -sa * gx + ca * gy
        half = 0.5 * res
        mask = (along >= along_m[0] - half) & (along <= along_m[1] + half)
        mask &= np.abs(across) <= 0.5 * (width_m + res)
        return np.s_[r0:r1, c0:c1], mask

    def clear_footprint(
        self, xy: tuple[float, float], yaw_rad: float, length_m: float, width_m: float
    ) -> int:
        """Mark the cells under the robot's body (a `length_m` × `width_m` rectangle at `xy`,
        heading `yaw_rad`, grown by half a cell) traversed: not lethal now nor after any later
        fuse (nor blocked). Returns how many lethal cells it cleared; `changed` is those
        cells."""
        if not (math.isfinite(length_m) and length_m > 0):
            raise InputError(f"clear_footprint needs a size > 0, got length {length_m!r}")
        strip = self._strip("clear_footprint", xy, yaw_rad, (-0.5 * length_m, 0.5 * length_m),
                            width_m)  # fmt: skip
        if strip is None:
            return 0
        win, body = strip
        cleared = body & self._lethal[win]
        self._traversed[win] |= body
        self._blocked[win] &= ~body
        self._lethal[win] &= ~body
        self.changed[win] = cleared
        return int(cleared.sum())

    def block_ahead(
        self,
        xy: tuple[float, float],
        yaw_rad: float,
        length_m: float,
        width_m: float,
        reach_m: float,
    ) -> int:
        """Mark the strip `reach_m` deep before the front of the robot's body (a `length_m` ×
        `width_m` rectangle at `xy`, heading `yaw_rad`; a negative `reach_m`: behind its back)
        lethal, now and after any later fuse, until the body stands on it
        (`clear_footprint`). Returns the cells newly lethal; `changed` is those cells."""
        if not (math.isfinite(reach_m) and reach_m != 0 and length_m > 0):
            raise InputError(f"block_ahead needs a reach != 0 and a length > 0, got {reach_m!r}")
        front = 0.5 * length_m
        span = (front, front + reach_m) if reach_m > 0 else (-front + reach_m, -front)
        strip = self._strip("block_ahead", xy, yaw_rad, span, width_m)
        if strip is None:
            return 0
        win, mask = strip
        new = mask & ~self._lethal[win]
        self._blocked[win] |= mask
        self._lethal[win] |= mask
        self.changed[win] = new
        return int(new.sum())

    @property
    def traversed(self) -> npt.NDArray[np.bool_]:
        """(H, W) bool copy: the cells `clear_footprint` marked traversable."""
        return self._traversed.copy()

    @property
    def blocked(self) -> npt.NDArray[np.bool_]:
        """(H, W) bool copy: the cells `block_ahead` marked lethal (and the body has not stood
        on since)."""
        return self._blocked.copy()

    def costmap(self) -> Costmap:
        """The global costmap now (copies: later fuses do not change it)."""
        return Costmap(
            self.spec,
            self._cost.copy(),
            self._unc.copy(),
            self._lethal.copy(),
            self._unknown.copy(),
            self._observed.copy(),
        )

    @property
    def known_fraction(self) -> float:
        """Share of the grid's cells seen so far."""
        return float(1.0 - self._unknown.mean())
