"""The probe's truth: the felt cost of a world's terrain, measured in the simulator, cached per
world beside the sample sets.

Two kinds, for two uses, from the same probe (`probe_truth`: the label's window and
measure, driven in a copy of the world):

- **at places** (`cached_truth`): the felt cost at `places` places of the online world chosen
  from the seed alone (`choose_places`, stratified by route); what a costmap is scored
  against (Table II's step 4, the demo). Cached as `truth-<set key>.npz` (places, strata, truth).
- **per terrain class** (`cached_oracle`): a terrain *class* is a (ground type, vegetation type)
  pair of the generator (`Terrain.ground`, `Terrain.vegetation`), the unit the offline and
  online worlds change by (docs/sim.md). Each class present in `MISSION_AREA` is probed at
  `per_class` places drawn from the seed, where the class holds over the whole crossing and no
  rock lies on it; its felt cost is the median of its finite probes (+inf: never crossed).
  What the Oracle's costmap paints (`arte.experiments.oracle`). Probed in the online world
  (the Oracle) or in the offline world of the same env and seed (the Offline Oracle: the same
  terrain layout, only the physical parameters differ). Cached as
  `oracle<ORACLE_VERSION>-<set key>.npz`, the set key naming the condition
  (`oracle1-env1-online-s0-n16-<hash>.npz`, `oracle1-env1-offline-s0-n16-<hash>.npz`; ids,
  felt, probes, names; the class of every node comes from the world, which is built either
  way).

The cache key (`runners.samples.cache_key`) holds the environment's parameters and the
supervision settings, so a changed world or label is probed again, never read stale. Ground
truth never feeds a learner: it scores, and it is the Oracle's bound.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import numpy.typing as npt

from arte.core.io import atomic_write
from arte.pipeline.config import ArteConfig
from arte.runners.samples import cache_key
from arte.runners.tour import ROAM_GOAL_RADIUS_M

if TYPE_CHECKING:
    from arte.sim.terrain import Terrain
    from arte.sim.world import SimWorld

STRATA = ("north", "north gap", "centre", "south gap", "south")
_BANDS = {"north": 10.0, "centre": 0.0, "south": -10.0}  # the bands' centre lines (y)
_GAPS = {"north gap": (3.5, 6.5), "south gap": (-6.5, -3.5)}


def choose_places(
    routes: dict[str, tuple[tuple[float, float], ...]], n: int, seed: int
) -> tuple[np.ndarray, list[str]]:
    """(n, 2) world places and their strata, from the seed alone: the same number in each of
    `STRATA` (the north band, the gap north of the centre, the centre band, the gap south of
    it, the south band), each band's half on its route's line (within 0.6 m) and half off it
    (1.5-3 m away: terrain the robot saw but never drove), away from the world's edge."""
    rng = np.random.default_rng([seed, 8128])
    per = n // len(STRATA)
    pts: list[tuple[float, float]] = []
    labels: list[str] = []
    for stratum in STRATA:
        for k in range(per):
            x = float(rng.uniform(-12.0, 12.0))
            if stratum in _GAPS:
                y = float(rng.uniform(*_GAPS[stratum]))
            else:
                y0 = _BANDS[stratum]
                on = k < per // 2
                off = (
                    float(rng.uniform(-0.6, 0.6))
                    if on
                    else float(rng.choice([-1, 1]) * rng.uniform(1.5, 3.0))
                )
                y = y0 + off
            pts.append((x, y))
            labels.append(stratum)
    del routes  # the bands are the routes' straight parts (envs.py): x in [-13, 13]
    return np.asarray(pts), labels


def probe_truth(
    world: Any,
    places: np.ndarray,
    config: Any,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """(N,) felt cost at (N, 2) world `places`, probed in a copy of `world` (the module
    the felt cost of `arte.experiments.evaluate`'s step 2): the robot crosses each place along the costmap's heading convention
    (`config`, an `ArteConfig`: its first heading, mapped to the world) and C_r is measured over
    the label's window with the label's own measure. A crossing with too few IMU samples in the
    window (the robot bounced off a stone and crossed fast or sideways) is probed again over
    1 m; still unmeasured: NaN (left out of every method's score alike). +inf: not crossable."""
    from arte.sim.probe import ProbeConfig, felt_cost_map
    from arte.supervision.cost import felt_cost

    heading_world = world.odom_origin.yaw_rad + config.costmap.headings_rad[0]
    measure = partial(felt_cost, config=config.supervision.felt)
    truth = felt_cost_map(
        world,
        places=places,
        yaw_rad=heading_world,
        config=ProbeConfig(length_m=config.supervision.window_m),
        measure=measure,
        progress=progress,
    ).astype(np.float64)
    bad = np.flatnonzero(np.isnan(truth))
    if bad.size:
        truth[bad] = felt_cost_map(
            world, places=places[bad], yaw_rad=heading_world,
            config=ProbeConfig(length_m=1.0), measure=measure,
        ).astype(np.float64)  # fmt: skip
    return truth


def truth_levels(truth: np.ndarray, bins: Any) -> np.ndarray:
    """The probe's felt cost on the class scale of `bins` (class / (K - 1)); +inf (not
    crossable) and NaN (unmeasured) kept."""
    level = np.where(np.isnan(truth), np.nan, np.inf)
    fin = np.isfinite(truth)
    level[fin] = bins.classify(truth[fin]) / (bins.k - 1)
    return level


def world_grid_map(world: Any) -> Any:
    """An empty `GridMap` in the odometry frame that covers the whole of `world` (with a 2 m
    margin): the map of everything seen, for scoring a model over every place."""
    from arte.mapping.config import GridMapConfig
    from arte.mapping.gridmap import GridMap

    center = world.odom_origin.inverse().transform_points(np.zeros((1, 3)))[0]
    hx, hy = world.terrain.half_extent_m
    return GridMap(
        GridMapConfig(size_m=2 * max(hx, hy) + 4.0), center_xy=(float(center[0]), float(center[1]))
    )


def read_places(cm: Any, odom_places: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cost, lethal) of costmap `cm` at (N, 2) odometry-frame places: cost NaN where the
    costmap does not know the place or it lies outside, lethal False outside."""
    rc = cm.spec.world_to_index(odom_places)
    inside = cm.spec.contains(rc)
    pred = np.full(len(odom_places), np.nan)
    lethal = np.zeros(len(odom_places), bool)
    r, c = rc[inside, 0], rc[inside, 1]
    pred[inside] = np.where(cm.unknown[r, c], np.nan, cm.cost[r, c])
    lethal[inside] = cm.lethal[r, c]
    return pred, lethal


ORACLE_VERSION = 1
"""The version of the class-truth cache files (in their names: a new probe, new files)."""
MISSION_AREA = (-20.0, -14.0, 20.0, 14.0)
"""(x0, y0, x1, y1), world metres: the start and goal pads, the three bands and the gaps."""
PER_CLASS = 16
"""Probes per class: about 100 per world (30 s), a class's value to a few per cent."""
MIN_NODES = 200
"""Classes with fewer nodes in the mission area (a few stray cells) are not probed; their
cells take the median of the probed classes."""

T = TypeVar("T")


def _cached(
    path: Path,
    read: Callable[[Any], T],
    make: Callable[[], T],
    arrays: Callable[[T], dict[str, np.ndarray]],
) -> T:
    """`read` of the npz at `path` if it is there; else `make`, written there (atomically) as
    `arrays` of it, and returned."""
    if path.is_file():
        with np.load(path) as z:
            return read(z)
    value = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: np.savez_compressed(f, **arrays(value)))  # type: ignore[arg-type]
    return value


def _probe_world(env: str, seed: int, condition: str = "online") -> SimWorld:
    """The world of `env` / `condition` / `seed` the probes drive in (the roaming tour's goal
    radius, as the sample sets' worlds; the simulator is imported only here: MuJoCo is heavy)."""
    from arte.sim import make_world

    return make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)


# ---------------------------------------------------------------------------------------------
# at places


def cached_truth(
    env: str, seed: int, places: int, config: ArteConfig, cache_dir: str | Path
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(places (N, 2) world, strata, felt cost (N,)) of the online world of `env` / `seed`
    (the module docstring); the world is built only when the cache lacks them."""
    path = Path(cache_dir) / f"truth-{cache_key(env, 'online', seed, places)}.npz"

    def make() -> tuple[np.ndarray, list[str], np.ndarray]:
        world = _probe_world(env, seed)
        xy, strata = choose_places(world.routes, places, seed)
        return xy, strata, probe_truth(world, xy, config)

    return _cached(
        path,
        lambda z: (z["places"], [str(s) for s in z["strata"]], z["truth"]),
        make,
        lambda v: {"places": v[0], "strata": np.array(v[1]), "truth": v[2]},
    )


# ---------------------------------------------------------------------------------------------
# per terrain class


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


def terrain_classes(terrain: Terrain) -> npt.NDArray[np.int32]:
    """(rows, cols) class id of every node: ground * 64 + vegetation + 1 (vegetation -1: none)."""
    return terrain.ground.astype(np.int32) * 64 + terrain.vegetation.astype(np.int32) + 1


def class_name(terrain: Terrain, cid: int) -> str:
    """ "ground/vegetation" of class `cid` ("-": no vegetation)."""
    g, v = divmod(int(cid), 64)
    veg = terrain.params.vegetations[v - 1].name if v > 0 else "-"
    return f"{terrain.params.grounds[g].name}/{veg}"


def _probe_places(
    terrain: Terrain,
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


def probe_classes(
    world: SimWorld, config: ArteConfig, seed: int, per_class: int = PER_CLASS
) -> OracleTruth:
    """Probe every class of `world`'s mission area at `per_class` places (the module
    docstring); `config` is the trial's `ArteConfig` (the label's window and measure, the
    costmap's heading)."""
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


def oracle_cache_path(
    env: str, seed: int, cache_dir: str | Path, condition: str = "online"
) -> Path:
    """The cache file of `cached_oracle`: `oracle<ORACLE_VERSION>-<set key>.npz`, the set key
    naming `condition` (the online files keep the names they always had)."""
    return (
        Path(cache_dir) / f"oracle{ORACLE_VERSION}-{cache_key(env, condition, seed, PER_CLASS)}.npz"
    )


def cached_oracle(
    env: str,
    seed: int,
    config: ArteConfig,
    cache_dir: str | Path,
    per_class: int = PER_CLASS,
    condition: str = "online",
) -> OracleTruth:
    """`probe_classes` of the `condition` world ("online": the Oracle's; "offline": the
    Offline Oracle's) of `env` / `seed`, cached (the module docstring). The file's name holds
    `PER_CLASS`, not `per_class` (as it has since the first files): give another `per_class`
    only with a cache folder of its own."""
    world = _probe_world(env, seed, condition)
    return _cached(
        oracle_cache_path(env, seed, cache_dir, condition),
        lambda z: OracleTruth(
            terrain_classes(world.terrain),
            z["ids"],
            z["felt"],
            z["probes"],
            tuple(str(s) for s in z["names"]),
        ),
        lambda: probe_classes(world, config, seed, per_class),
        lambda t: {"ids": t.ids, "felt": t.felt, "probes": t.probes, "names": np.array(t.names)},
    )


__all__ = [
    "MISSION_AREA",
    "ORACLE_VERSION",
    "PER_CLASS",
    "OracleTruth",
    "cached_oracle",
    "cached_truth",
    "class_name",
    "oracle_cache_path",
    "probe_classes",
    "terrain_classes",
]
