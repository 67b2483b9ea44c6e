"""The map a robot keeps from an earlier tour of the same ground, priced by the model it has now.

A robot that has driven an area before (Table II's online tour, the 500 online samples it
learns from before its drive) has seen far more of it than its 20 m local map holds: every
scan of the tour, in the odometry frame of the tour's start. When the drive starts where the
tour started (the environments' common start), that frame is the drive's own, and the tour's
map can be priced with the drive's model and fused into the planner's global costmap before
the first local costmap comes: the planner then weighs a detour against the whole stretch
ahead, not only against the few metres its local map has seen (docs/table2.md, "Why ARTE
still drives env1's road").

`PriorMap` holds what the tour's map gives the costmap, C_n, the known and the lethal cells
on the map's grid, and nothing of the simulator's truth: the tour's scans placed by its own
odometry, with the loop's evidence (`runners.truth.world_grid_map` sizes the grid to the
mission area, as the mission's goal is given in it). `price` makes its costmap with the
loop's model now (the Mean rule without one); `PriorPricing` re-prices it after learning
steps, at most once a `period_s` of the drive's time, so the prior follows the model as the
local costmap does. The global map's rule keeps the best-observed view of each cell
(`planning.global_map`): where the drive sees a cell at least as well as the tour did, its own
view wins.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.threads import torch_threads
from arte.core.types import GridSpec
from arte.costmap.build import mean_costmap, model_costmap

if TYPE_CHECKING:
    from arte.mapping.gridmap import GridMap
    from arte.pipeline.arte import Arte

PRIOR_PERIOD_S = 2.0
"""Simulated (or wall) seconds between two pricings of the prior while the model learns: a
pricing of a 54 m map takes tens of milliseconds, a learning step comes every cycle while the
replay lasts."""


def keep_last_scan(gmap: GridMap, arte: Arte) -> None:
    """Insert `arte`'s last placed scan into `gmap` (odometry frame) with the loop's own
    evidence: the body's footprint at the loop's latest pose, then the scan with its origin
    (rays), so that `gmap` judges a tall cell as the loop's map does. A tour's map is kept so
    (`collect_tour(world_map=...)`), as is Table II's map of everything a drive saw."""
    if arte.last_scan_map is None:
        return
    if arte.pose is not None:
        gmap.mark_traversed(arte.pose, arte.robot)
    gmap.insert(arte.last_scan_map, origin=arte.last_scan_origin)


@dataclass(frozen=True, slots=True)
class PriorMap:
    """A tour's map as the costmap needs it (see the module docstring).

    Attributes:
        spec: the map's grid (odometry frame of the tour's start).
        cn: (3, H, W) float32, C_n (height, slope, roughness) in [0, 1].
        known: (H, W) bool, cells with returns.
        lethal: (H, W) bool, the constraint map's lethal cells.
    """

    spec: GridSpec
    cn: npt.NDArray[np.float32]
    known: npt.NDArray[np.bool_]
    lethal: npt.NDArray[np.bool_]

    def __post_init__(self) -> None:
        h, w = self.spec.shape
        if self.cn.shape != (3, h, w) or self.known.shape != (h, w) or self.lethal.shape != (h, w):
            raise InputError(
                f"a prior map's layers must be (3, {h}, {w}) and ({h}, {w}), got "
                f"{self.cn.shape}, {self.known.shape}, {self.lethal.shape}"
            )
        if not np.isfinite(self.cn).all():
            raise InputError("a prior map's C_n must be finite")

    @classmethod
    def from_gridmap(cls, gmap: GridMap) -> PriorMap:
        """The layers of `gmap` now (its C_n, known and lethal cells)."""
        lay = gmap.layers()
        return cls(
            lay.spec,
            gmap.nature_cost(lay).astype(np.float32),
            np.asarray(lay.known, bool),
            np.asarray(gmap.constraint_mask(lay), bool),
        )

    @property
    def known_fraction(self) -> float:
        """Share of the map's cells with returns."""
        return float(self.known.mean())

    def overlaid(self, seen: PriorMap) -> PriorMap:
        """This map with `seen` (a map of the same grid) laid over it: where `seen` knows a
        cell (or marks it lethal) its C_n, known and lethal replace this map's. The map a robot
        keeps of a tour and of its drive since, each cell as it last saw it."""
        if seen.spec != self.spec:
            raise InputError(
                f"a map laid over a prior map must have its grid, got {seen.spec} over {self.spec}"
            )
        over = seen.known | seen.lethal
        return PriorMap(
            self.spec,
            np.where(seen.known[None], seen.cn, self.cn).astype(np.float32),
            self.known | seen.known,
            np.where(over, seen.lethal, self.lethal),
        )

    def price(self, arte: Arte) -> Costmap:
        """The prior's costmap with `arte`'s model now (the Mean rule if it has none), with the
        loop's costmap settings."""
        cfg = arte.config.costmap
        if arte.model is None:
            return mean_costmap(self.cn, self.known, self.lethal, self.spec, cfg)
        with torch_threads(arte.config.costmap_threads):
            return model_costmap(arte.model, self.cn, self.known, self.lethal, self.spec, cfg)

    def save(self, path: str | Path) -> Path:
        """Write the map to `path` (.npz, atomically: a new name, then renamed)."""
        p = Path(path)
        tmp = p.with_name(f"{p.name}.{os.getpid()}.tmp.npz")
        s = self.spec
        np.savez_compressed(
            tmp,
            cn=self.cn.astype(np.float32),
            known=self.known,
            lethal=self.lethal,
            resolution_m=np.float64(s.resolution_m),
            shape=np.array(s.shape, np.int64),
            origin_xy=np.array(s.origin_xy, np.float64),
        )
        tmp.replace(p)
        return p

    @classmethod
    def load(cls, path: str | Path) -> PriorMap:
        """Read a map `save` wrote; InputError naming the file if it is missing or not one."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"prior map {p} is missing")
        try:
            with np.load(p) as z:
                spec = GridSpec(
                    float(z["resolution_m"]),
                    (int(z["shape"][0]), int(z["shape"][1])),
                    (float(z["origin_xy"][0]), float(z["origin_xy"][1])),
                )
                return cls(spec, z["cn"].astype(np.float32), z["known"].astype(bool),
                           z["lethal"].astype(bool))  # fmt: skip
        except (OSError, KeyError, ValueError, IndexError) as exc:
            raise InputError(f"{p}: not a prior map ({exc})") from exc


class PriorPricing:
    """When to price a `PriorMap` again: at the start, then after the model has learned, at
    most once every `period_s` seconds of the drive's clock.

    With `seen` (a `GridMap` of the prior's grid that the caller keeps of everything the drive
    has seen, e.g. with `keep_last_scan`), each pricing after the first prices the prior with
    `seen` laid over it (`PriorMap.overlaid`): the planner's map then follows the model on every
    place seen, not only on the tour's and on the local map's. Without it, a place the drive
    left keeps the price of the model of when it left (`planning.global_map`: its best view).

    Attributes:
        pricings: how many costmaps `due_costmap` gave.
    """

    def __init__(
        self, prior: PriorMap, period_s: float = PRIOR_PERIOD_S, seen: GridMap | None = None
    ) -> None:
        if not (math.isfinite(period_s) and period_s >= 0):
            raise InputError(f"the prior's period must be a finite time >= 0, got {period_s!r}")
        if seen is not None and seen.spec != prior.spec:
            raise InputError(
                f"the map of what the drive saw must have the prior's grid, got {seen.spec} "
                f"for {prior.spec}"
            )
        self.prior = prior
        self.seen = seen
        self.period_s = float(period_s)
        self.pricings = 0
        self._steps: int | None = None
        self._last_s = -math.inf

    def due_costmap(self, arte: Arte, now_s: float) -> Costmap | None:
        """The prior priced by `arte`'s model if it was never priced, or if the model learned
        since the last pricing and `period_s` has passed; else None."""
        first = self._steps is None
        learned = not first and arte.step_count != self._steps
        if not first and not (learned and now_s - self._last_s >= self.period_s):
            return None
        self._steps, self._last_s = arte.step_count, now_s
        self.pricings += 1
        if self.seen is None or first:
            return self.prior.price(arte)
        return self.prior.overlaid(PriorMap.from_gridmap(self.seen)).price(arte)


__all__ = ["PRIOR_PERIOD_S", "PriorMap", "PriorPricing", "keep_last_scan"]
