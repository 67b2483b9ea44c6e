"""`arte bench planner`: RRTx against the grid optimum (scipy's Dijkstra), same run, same field.

The map: 40 m × 40 m at 0.1 m (400 × 400), smooth random costs in [0, 1] (Gaussian-filtered
noise, σ = 1.5 m, stretched to the full range), eight lethal discs (0.8–2 m), three unknown
discs; start and goal near opposite corners. Every cost is `path_cost` of the returned
polyline on the same field, so RRTx (any-angle) and the 8-connected grid are scored alike.

Measured: the initial solve (time until RRTx's path cost is within 1.05 × the grid optimum, and
the ratio reached at 1 s), the grid reference's time and cost; then replanning latency
(`update_costmap`, p50/p95) after changes ON the current path (a disc of raised cost that the path
crosses) and OFF it (a disc at least 8 m from the path), and the path cost after each replan over
a from-scratch grid optimum on the new field.

The first solve (what the closed loop does before it moves: `FIRST_SOLVE_SAMPLES` samples, a
count, with the coarse-grid warm start, `RRTx.plan(warm_start=True)`): its cost over the grid
optimum and its time, with and without the warm start, on this map and, with `maps_dir`, on
every saved planner map of a Table II store (`<out>/maps/<key>.npz`: the fused global costmap
at the end of the run, from the run's start to its goal, both mapped into its odometry frame).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from arte.core.costmap import Costmap
from arte.core.types import GridSpec
from arte.planning import CostField, PlannerConfig, RRTx, grid_path, path_cost

FIRST_SOLVE_SAMPLES = 4000
"""The closed loop's first solve (`NavigateConfig().navigator.initial_samples`; a test keeps them equal)."""
START_XY = (-17.0, -17.0)
GOAL_XY = (17.0, 17.0)


def synthetic_costmap(seed: int = 0, cells: int = 400, resolution_m: float = 0.1) -> Costmap:
    """The benchmark's costmap: smooth costs, lethal and unknown discs, start and goal free."""
    rng = np.random.default_rng(seed)
    spec = GridSpec(resolution_m, (cells, cells), (-cells * resolution_m / 2,) * 2)
    noise = gaussian_filter(rng.standard_normal((cells, cells)), 1.5 / resolution_m)
    lo, hi = np.percentile(noise, [2, 98])
    cost = np.clip((noise - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)
    gx, gy = spec.cell_centers()
    half = cells * resolution_m / 2
    lethal = np.zeros((cells, cells), np.bool_)
    unknown = np.zeros((cells, cells), np.bool_)
    ends = np.array([START_XY, GOAL_XY]) * (cells * resolution_m / 40.0)
    for mask, count, (rmin, rmax) in ((lethal, 8, (0.8, 2.0)), (unknown, 3, (1.5, 3.0))):
        k = 0
        while k < count:
            cx, cy = rng.uniform(-0.8 * half, 0.8 * half, 2)
            rad = rng.uniform(rmin, rmax)
            if np.min(np.hypot(ends[:, 0] - cx, ends[:, 1] - cy)) < rad + 2.0:
                continue
            mask |= (gx - cx) ** 2 + (gy - cy) ** 2 <= rad * rad
            k += 1
    unknown &= ~lethal
    unc = np.where(unknown, 1.0, 0.1).astype(np.float32)
    return Costmap(spec, cost, unc, lethal, unknown)


def with_disc(costmap: Costmap, xy: tuple[float, float], radius_m: float, rise: float) -> Costmap:
    """A copy with the cost of a disc raised by `rise` (clipped to [0, 1])."""
    gx, gy = costmap.spec.cell_centers()
    m = (gx - xy[0]) ** 2 + (gy - xy[1]) ** 2 <= radius_m**2
    cost = costmap.cost.copy()
    cost[m] = np.clip(cost[m] + rise, 0.0, 1.0)
    return Costmap(costmap.spec, cost, costmap.uncertainty, costmap.lethal, costmap.unknown)


@dataclass(slots=True)
class PlannerBench:
    """Figures of one run (seconds are wall clock, 1 thread)."""

    map_cells: int
    grid_ms: float
    grid_cost: float
    time_to_1_05_s: float
    ratio_at_1s: float
    samples_at_1s: int
    nodes_at_1s: int
    ratio_final: float
    final_samples: int
    curve: list[tuple[float, int, float]] = field(default_factory=list)
    replan_on_p50_ms: float = math.nan
    replan_on_p95_ms: float = math.nan
    replan_on_ratio_p50: float = math.nan
    replan_on_ratio_max: float = math.nan
    replan_off_p50_ms: float = math.nan
    replan_off_p95_ms: float = math.nan
    replan_off_ratio_p50: float = math.nan
    replan_off_ratio_max: float = math.nan
    grid_replan_p50_ms: float = math.nan
    changes: int = 0
    first_solve_samples: int = 0
    first_solve_ratio: float = math.nan
    first_solve_s: float = math.nan
    first_solve_cold_ratio: float = math.nan
    first_solve_cold_s: float = math.nan
    table2: dict[str, dict[str, float]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _warm_up() -> None:
    """Compile (or load) the numba kernels on a tiny map so no timing includes it."""
    cm = synthetic_costmap(seed=1, cells=80, resolution_m=0.5)
    p = RRTx(cm, (17.0, 17.0))
    p.plan((-17.0, -17.0), max_samples=300)
    p.update_costmap(with_disc(cm, (0.0, 0.0), 3.0, 0.5))
    path_cost(p.field, p.path())


def first_solve(
    cm: Costmap,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    samples: int = FIRST_SOLVE_SAMPLES,
    warm_start: bool = True,
    seed: int = 0,
    config: PlannerConfig | None = None,
) -> tuple[float, float]:
    """(path cost, seconds) of a fresh RRTx's first solve of `samples` samples (inf: none)."""
    t0 = time.perf_counter()
    p = RRTx(cm, goal_xy, config, seed=seed)
    c = p.plan(start_xy, max_samples=samples, warm_start=warm_start)
    return c, time.perf_counter() - t0


@dataclass(slots=True)
class MapFirstSolve:
    """The first solve on one saved Table II planner map."""

    key: str
    env: str
    grid_cost: float
    ratio: float
    seconds: float
    cold_ratio: float
    cold_seconds: float


def table2_maps_first_solve(
    maps_dir: str | os.PathLike[str],
    samples: int = FIRST_SOLVE_SAMPLES,
    seed: int = 0,
    config: PlannerConfig | None = None,
    cold: bool = True,
) -> list[MapFirstSolve]:
    """The first solve (warm start; and cold, without it, when `cold`) on every
    `maps_dir/*.npz` of a Table II store, from its start to its goal, against the grid
    optimum on the same field. Maps where the grid finds no path (the end-of-run map may wall
    the start in) or the start or goal is invalid are left out."""
    from arte.core.costmap import read_costmap, to_odom
    from arte.core.errors import InputError

    _warm_up()
    out = []
    for f in sorted(Path(maps_dir).glob("*.npz")):
        with np.load(f) as z:
            if "planner_cost" not in z:
                continue
            cm = read_costmap(z, "planner")
            ends = to_odom(np.stack([z["start_xy"], z["goal_xy"]]), z["odom_to_world"])
        s = (float(ends[0, 0]), float(ends[0, 1]))
        g = (float(ends[1, 0]), float(ends[1, 1]))
        try:
            ref = grid_path(CostField.from_costmap(cm, config), s, g)
        except InputError:
            continue
        if not math.isfinite(ref.cost):
            continue
        c, t = first_solve(cm, s, g, samples, True, seed, config)
        cc, ct = first_solve(cm, s, g, samples, False, seed, config) if cold else (math.nan,) * 2
        out.append(
            MapFirstSolve(
                f.stem, f.stem.split("-")[0], ref.cost, c / ref.cost, t, cc / ref.cost, ct
            )
        )
    return out


def summarise_first_solves(rows: list[MapFirstSolve]) -> dict[str, dict[str, float]]:
    """Per env (and "all"): maps, median and worst ratio (warm, cold), median and max seconds,
    and how many maps stay within 1.05."""
    groups: dict[str, list[MapFirstSolve]] = {}
    for r in rows:
        groups.setdefault(r.env, []).append(r)
        groups.setdefault("all", []).append(r)
    out = {}
    for env, rs in groups.items():
        ratio = np.array([r.ratio for r in rs])
        cold = np.array([r.cold_ratio for r in rs])
        secs = np.array([r.seconds for r in rs])
        out[env] = {
            "maps": len(rs),
            "ratio_median": float(np.median(ratio)),
            "ratio_worst": float(np.max(ratio)),
            "within_1_05": int(np.sum(ratio <= 1.05)),
            "cold_ratio_median": float(np.median(cold)),
            "cold_ratio_worst": float(np.max(cold)),
            "seconds_median": float(np.median(secs)),
            "seconds_max": float(np.max(secs)),
        }
    return out


def run(
    seed: int = 0,
    changes: int = 30,
    solve_s: float = 3.0,
    config: PlannerConfig | None = None,
    first_samples: int = FIRST_SOLVE_SAMPLES,
    maps_dir: str | os.PathLike[str] | None = None,
) -> PlannerBench:
    """Run the benchmark (see the module docstring)."""
    cfg = config or PlannerConfig()
    _warm_up()
    cm = synthetic_costmap(seed)
    fld = CostField.from_costmap(cm, cfg)
    t0 = time.perf_counter()
    ref = grid_path(fld, START_XY, GOAL_XY)
    grid_ms = (time.perf_counter() - t0) * 1e3

    planner = RRTx(cm, GOAL_XY, cfg, seed=seed)
    curve: list[tuple[float, int, float]] = []
    elapsed = 0.0
    t_hit = math.inf
    at1: tuple[float, int, int] | None = None
    while elapsed < solve_s:
        t0 = time.perf_counter()
        c = planner.plan(START_XY, max_samples=256)
        elapsed += time.perf_counter() - t0
        ratio = c / ref.cost
        curve.append((elapsed, planner.samples, ratio))
        if at1 is None and elapsed >= 1.0:
            prev = curve[-2] if len(curve) > 1 else curve[-1]
            at1 = (prev[2], prev[1], planner.n_nodes)
        if ratio <= 1.05 and not math.isfinite(t_hit):
            t_hit = elapsed
        if math.isfinite(t_hit) and elapsed >= 1.0:
            break
    if at1 is None:
        at1 = (curve[-1][2], curve[-1][1], planner.n_nodes)
    res = PlannerBench(
        map_cells=cm.spec.shape[0],
        grid_ms=grid_ms,
        grid_cost=ref.cost,
        time_to_1_05_s=t_hit,
        ratio_at_1s=at1[0],
        samples_at_1s=at1[1],
        nodes_at_1s=at1[2],
        ratio_final=curve[-1][2],
        final_samples=planner.samples,
        curve=curve,
        changes=changes,
    )
    res.first_solve_samples = first_samples
    for warm in (True, False):
        c, t = first_solve(cm, START_XY, GOAL_XY, first_samples, warm, seed, cfg)
        if warm:
            res.first_solve_ratio, res.first_solve_s = c / ref.cost, t
        else:
            res.first_solve_cold_ratio, res.first_solve_cold_s = c / ref.cost, t
    if maps_dir is not None:
        res.table2 = summarise_first_solves(
            table2_maps_first_solve(maps_dir, first_samples, seed, cfg)
        )
    if changes:
        _replan(planner, cm, res, changes, seed, cfg)
    return res


def _replan(
    planner: RRTx, cm: Costmap, res: PlannerBench, changes: int, seed: int, cfg: PlannerConfig
) -> None:
    rng = np.random.default_rng(seed + 1)
    half = cm.spec.size_m[0] / 2
    out: dict[str, tuple[list[float], list[float]]] = {"on": ([], []), "off": ([], [])}
    grid_s: list[float] = []
    for k in range(2 * changes):
        kind = "on" if k % 2 == 0 else "off"
        path = planner.path()
        if kind == "on":
            # a point of the path's middle part (not at the robot or the goal)
            seg = path[len(path) // 5 : max(len(path) * 4 // 5, len(path) // 5 + 1)]
            xy = tuple(seg[rng.integers(len(seg))])
        else:
            while True:
                xy = tuple(rng.uniform(-0.9 * half, 0.9 * half, 2))
                if np.min(np.hypot(path[:, 0] - xy[0], path[:, 1] - xy[1])) > 8.0:
                    break
        cm = with_disc(cm, (float(xy[0]), float(xy[1])), 1.0, 0.6)
        t0 = time.perf_counter()
        planner.update_costmap(cm)
        dt = time.perf_counter() - t0
        t0 = time.perf_counter()
        ref = grid_path(planner.field, START_XY, GOAL_XY)
        grid_s.append(time.perf_counter() - t0)
        out[kind][0].append(dt)
        out[kind][1].append(planner.path_cost() / ref.cost)
    for kind, (ts, rs) in out.items():
        ms = np.asarray(ts) * 1e3
        setattr(res, f"replan_{kind}_p50_ms", float(np.percentile(ms, 50)))
        setattr(res, f"replan_{kind}_p95_ms", float(np.percentile(ms, 95)))
        setattr(res, f"replan_{kind}_ratio_p50", float(np.median(rs)))
        setattr(res, f"replan_{kind}_ratio_max", float(np.max(rs)))
    res.grid_replan_p50_ms = float(np.percentile(np.asarray(grid_s) * 1e3, 50))
