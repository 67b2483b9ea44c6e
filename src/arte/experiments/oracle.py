"""The Oracle costmap: the same planner and tracker on the simulator's true felt cost.

Table II's Oracle row bounds what any learned costmap can reach. It drives with ARTE's own map
(the LiDAR's constraint map decides what is lethal, as for every method), but the cost of a cell
is the felt cost of its terrain class, measured in the simulator:

- a terrain *class* is a (ground type, vegetation type) pair of the generator (`Terrain.ground`,
  `Terrain.vegetation`): the properties that change between the offline and the online world
  (friction, micro- and meso-roughness, softness, drag) are set per class (docs/sim.md);
- each class present in the mission area is probed at `per_class` places drawn from the trial's
  seed, where the class holds over the whole crossing and no rock lies on it, with the probe of
  `evaluate.probe_truth` (the label's window and measure, the costmap's first heading);
- a class's felt cost is the median of its finite probes (a class never crossed is +inf: the
  top of the scale);
- on the trial's C_r bins (class / (K - 1), `evaluate.truth_levels`) that is the Oracle's cost,
  everywhere on the terrain: the Oracle knows the cost of cells it has not seen (it is a bound).

Why classes and not a grid of probes: the route choice of Table II is between bands of different
terrain (the road, the detours); a class value carries exactly that, and 16 probes a class (about
100 per world, 30 s) measure it to a few per cent, where a 0.5 m probe grid over the mission area
would take 1,300 probes per world. What the class value leaves out (the meso-relief's variation
inside a class, hidden stones) is the part a route choice averages over. The probes are cached
per world beside the sample sets.

Ground truth never feeds a learner: the Oracle is a row of the study, not part of `Arte`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.io import atomic_write

ORACLE_VERSION = 1
MISSION_AREA = (-20.0, -14.0, 20.0, 14.0)
"""(x0, y0, x1, y1), world metres: the start and goal pads, the three bands and the gaps."""
PER_CLASS = 16
MIN_NODES = 200
"""Classes with fewer nodes in the mission area (a few stray cells) are not probed; their
cells take the median of the probed classes."""


@dataclass(frozen=True, slots=True)
class OracleTruth:
    """The felt cost of every terrain class of one world.

    Attributes:
        classes: (rows, cols) int32 class id of every terrain node (ground * 64 + vegetation + 1).
        ids: (C,) int32 the probed classes.
        felt: (C,) float64 median felt cost of each probed class (+inf: never crossed).
        probes: (C, per_class) float64 every probe (NaN unmeasured, +inf not crossable).
        names: (C,) "ground/vegetation" of each class.
    """

    classes: npt.NDArray[np.int32]
    ids: npt.NDArray[np.int32]
    felt: npt.NDArray[np.float64]
    probes: npt.NDArray[np.float64]
    names: tuple[str, ...]

    def class_felt(self) -> dict[int, float]:
        """{class id: felt cost}, the unprobed classes at the median of the probed ones."""
        fin = self.felt[np.isfinite(self.felt)]
        fill = float(np.median(fin)) if fin.size else 0.0
        out = {int(i): float(v) for i, v in zip(self.ids, self.felt, strict=True)}
        for i in np.unique(self.classes):
            out.setdefault(int(i), fill)
        return out


def terrain_classes(terrain: Any) -> npt.NDArray[np.int32]:
    """(rows, cols) class id of every node: ground * 64 + vegetation + 1 (vegetation -1: none)."""
    return terrain.ground.astype(np.int32) * 64 + terrain.vegetation.astype(np.int32) + 1


def class_name(terrain: Any, cid: int) -> str:
    g, v = divmod(int(cid), 64)
    veg = terrain.params.vegetations[v - 1].name if v > 0 else "-"
    return f"{terrain.params.grounds[g].name}/{veg}"


def _probe_places(
    terrain: Any,
    classes: npt.NDArray[np.int32],
    heading: float,
    length_m: float,
    seed: int,
    per_class: int,
) -> dict[int, npt.NDArray[np.float64]]:
    """{class id: (k, 2) world places}: nodes of the mission area whose crossing (the stretch
    of `length_m` along `heading`, the robot's width across) stays in their class, off rocks."""
    gx, gy = terrain.spec.cell_centers()
    x0, y0, x1, y1 = MISSION_AREA
    inside = (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
    rng = np.random.default_rng([int(seed), 4242])
    c, s = np.cos(heading), np.sin(heading)
    out: dict[int, npt.NDArray[np.float64]] = {}
    for cid in np.unique(classes[inside]):
        rows, cols = np.nonzero(inside & (classes == cid))
        if rows.size < MIN_NODES:
            continue
        order = rng.permutation(rows.size)
        chosen: list[tuple[float, float]] = []
        for k in order[: 50 * per_class]:
            px, py = float(gx[rows[k], cols[k]]), float(gy[rows[k], cols[k]])
            along = np.linspace(-length_m / 2 - 0.3, length_m / 2 + 0.3, 9)
            across = np.linspace(-0.35, 0.35, 5)
            a, b = np.meshgrid(along, across)
            qx, qy = px + a * c - b * s, py + a * s + b * c
            r, q = terrain.nearest_index(qx.ravel(), qy.ravel())
            if np.all(classes[r, q] == cid) and np.all(terrain.rock_height_m[r, q] < 0.03):
                chosen.append((px, py))
                if len(chosen) == per_class:
                    break
        if chosen:
            out[int(cid)] = np.asarray(chosen)
    return out


def probe_classes(world: Any, config: Any, seed: int, per_class: int = PER_CLASS) -> OracleTruth:
    """Probe every class of `world`'s mission area at `per_class` places (the module
    docstring); `config` is the trial's `ArteConfig` (the label's window and measure, the
    costmap's heading)."""
    from arte.experiments.evaluate import probe_truth

    terrain = world.terrain
    classes = terrain_classes(terrain)
    heading = world.odom_origin.yaw_rad + config.costmap.headings_rad[0]
    places = _probe_places(terrain, classes, heading, config.supervision.window_m, seed, per_class)
    ids = np.array(sorted(places), np.int32)
    probes = np.full((ids.size, per_class), np.nan)
    for i, cid in enumerate(ids):
        v = probe_truth(world, places[int(cid)], config)
        probes[i, : v.size] = v
    felt = np.full(ids.size, np.inf)
    for i in range(ids.size):
        row = probes[i][~np.isnan(probes[i])]
        if row.size:
            felt[i] = float(np.median(row))  # inf probes count: a class often stuck is high
    names = tuple(class_name(terrain, int(c)) for c in ids)
    return OracleTruth(classes, ids, felt, probes, names)


def cached_oracle(
    env: str, seed: int, config: Any, cache_dir: str | Path, per_class: int = PER_CLASS
) -> OracleTruth:
    """`probe_classes` of the online world of `env` / `seed`, cached as `oracle-<set key>.npz`
    beside the sample sets (the key holds the environment's parameters and the label's
    settings)."""
    from arte.experiments.drive import ROAM_GOAL_RADIUS_M
    from arte.experiments.learnability import cache_key
    from arte.sim import make_world

    path = (
        Path(cache_dir) / f"oracle{ORACLE_VERSION}-{cache_key(env, 'online', seed, PER_CLASS)}.npz"
    )
    world = make_world(env, "online", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    if path.is_file():
        with np.load(path) as z:
            return OracleTruth(
                terrain_classes(world.terrain), z["ids"], z["felt"], z["probes"],
                tuple(str(s) for s in z["names"]),
            )  # fmt: skip
    truth = probe_classes(world, config, seed, per_class)

    def write(f: Any) -> None:
        np.savez_compressed(
            f, ids=truth.ids, felt=truth.felt, probes=truth.probes, names=np.array(truth.names)
        )

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, write)
    return truth


class OracleArte:
    """`navigate`'s ARTE with the costmap's cost replaced by the Oracle's (lethal cells and the
    map stay the wrapped `Arte`'s, whose method should be `mean`: it learns nothing).

    Args:
        arte: the loop.
        truth: the world's class felt costs.
        bins: the trial's C_r bins (the class scale every method's costmap is on).
        world: the simulated world: its terrain (the class of a place) and the odometry
            frame's pose in it now (`odom_to_world`, with the drift so far), as the scoring
            uses them; the loop never sees either.
    """

    def __init__(self, arte: Any, truth: OracleTruth, bins: Any, world: Any):
        from arte.experiments.evaluate import truth_levels

        self._arte = arte
        self._terrain = world.terrain
        self._world = world
        felt = truth.class_felt()
        ids = np.array(sorted(felt), np.int64)
        levels = truth_levels(np.array([felt[int(i)] for i in ids]), bins)
        levels = np.where(np.isfinite(levels), levels, 1.0)
        lut = np.zeros(int(truth.classes.max()) + 1, np.float32)
        lut[ids] = levels
        self._lut = lut
        self._classes = truth.classes
        self._source: Costmap | None = None
        self._costmap: Costmap | None = None

    def process(self, *args: Any, **kwargs: Any) -> Any:
        return self._arte.process(*args, **kwargs)

    @property
    def costmap(self) -> Costmap | None:
        cm = self._arte.costmap
        if cm is None:
            return None
        if cm is not self._source:
            self._source = cm
            self._costmap = self.oracle_costmap(cm)
        return self._costmap

    def oracle_costmap(self, cm: Costmap) -> Costmap:
        """`cm` with the Oracle's cost in every cell on the terrain (known), lethal kept."""
        gx, gy = cm.spec.cell_centers()
        pts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        w = self._world.odom_to_world().transform_points(pts)
        hx, hy = self._terrain.half_extent_m
        on = (np.abs(w[:, 0]) <= hx) & (np.abs(w[:, 1]) <= hy)
        r, c = self._terrain.nearest_index(w[:, 0], w[:, 1])
        cost = self._lut[self._classes[r, c]].reshape(gx.shape)
        on = on.reshape(gx.shape)
        cost = np.where(on, cost, cm.cost).astype(np.float32)
        unknown = cm.unknown & ~on
        return Costmap(cm.spec, cost, np.zeros_like(cm.uncertainty), cm.lethal.copy(), unknown)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._arte, name)


__all__ = [
    "MISSION_AREA",
    "ORACLE_VERSION",
    "PER_CLASS",
    "OracleArte",
    "OracleTruth",
    "cached_oracle",
    "probe_classes",
    "terrain_classes",
]
