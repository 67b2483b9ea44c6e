"""One constraint-map run (`measure_run`; `run_spec`, the sweep engine's run function) and
the study on the engine (`ConstraintStudy`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from arte.core.errors import InputError
from arte.core.types import PointCloud
from arte.experiments.constraint_map.report import write_report
from arte.experiments.constraint_map.spec import (
    RESULT_VERSION,
    ROCK_NODE_M,
    CMSpec,
    RunResult,
    check_record,
)
from arte.mapping.config import GridMapConfig
from arte.pipeline.arte import Arte
from arte.pipeline.config import ArteConfig
from arte.runners.tour import drive, robot_geometry
from arte.sweep import Result, ResultStore, Standing
from arte.sweep.records import JsonObject


class _MapOnly(Arte):
    """ARTE's loop without the costmap (the study reads the map only; the costmap is the
    slowest stage and changes nothing the map holds)."""

    def _refresh_costmap(self) -> None:
        self._dirty = False


def run_spec(spec: CMSpec) -> JsonObject:
    """One run of the study (the engine's run function): `measure_run`'s figures as JSON."""
    r = measure_run(spec.env, spec.seed, spec.route, spec.map, **spec.settings)
    return r.to_json()


def _obstacle_distance(terrain, rocks, obstacle_height_m: float):  # type: ignore[no-untyped-def]
    """(distance to the nearest obstacle node per terrain node, metres; obstacle id per node,
    -1 elsewhere) on the terrain's node grid; obstacles: rocks at least `obstacle_height_m`."""
    rock_h = np.asarray(terrain.rock_height_m)
    shape = rock_h.shape
    owner = np.full(shape, -1, np.int64)
    res = float(terrain.params.resolution_m)
    for q, rock in enumerate(rocks):
        if rock.height_m < obstacle_height_m:
            continue
        reach = 1.2 * rock.radius_m + res
        xs = np.arange(rock.x - reach, rock.x + reach + res / 2, res / 2)
        gx, gy = np.meshgrid(xs, np.arange(rock.y - reach, rock.y + reach + res / 2, res / 2))
        inside = np.hypot(gx - rock.x, gy - rock.y) <= 1.2 * rock.radius_m
        r, c = terrain.nearest_index(gx[inside], gy[inside])
        on = rock_h[r, c] > ROCK_NODE_M
        owner[r[on], c[on]] = q
    obstacle = owner >= 0
    if not obstacle.any():
        return np.full(shape, np.inf), owner
    dist = ndimage.distance_transform_edt(~obstacle) * res
    return dist, owner


def measure_run(
    env: str,
    seed: int,
    route: str = "direct",
    map_config: GridMapConfig | None = None,
    condition: str = "online",
    snapshot_every: int = 5,
    obstacle_height_m: float = 0.2,
    recall_height_m: float = 0.25,
    margin_m: float = 0.3,
    near_path_m: float = 5.0,
    recall_window_m: float = 1.0,
    max_time_s: float = 150.0,
) -> RunResult:
    """Drive `route` of `env` (seed `seed`) and score the constraint map (module docstring)."""
    from arte.sim import make_world

    world = make_world(env, condition, seed)
    if route not in world.routes:
        raise InputError(f"unknown route {route!r}; routes: {', '.join(world.routes)}")
    base = ArteConfig()
    cfg = replace(base, method="mean", robot=robot_geometry(world), map=map_config or base.map)
    arte = _MapOnly(cfg)
    terrain = world.terrain
    rocks = list(terrain.rocks)
    dist, _ = _obstacle_distance(terrain, rocks, obstacle_height_m)
    dist_tall, owner = _obstacle_distance(terrain, rocks, recall_height_m + 1e-9)
    veg = np.asarray(terrain.vegetation)
    res = cfg.map.resolution_m
    cell_m2 = res * res
    snaps: list[np.ndarray] = []  # world (x, y) of the lethal cells
    snap_xy: list[tuple[float, float]] = []  # robot (world) at each snapshot
    totals = {"lethal": 0.0, "near": 0.0, "tall": 0.0, "veg": 0.0}
    count = [0]

    def on_scan(_: PointCloud) -> None:
        count[0] += 1
        if count[0] % snapshot_every or arte.map is None:
            return
        lethal = arte.map.constraint_mask()
        rr, cc = np.nonzero(lethal)
        cx, cy = arte.map.spec.cell_centers()
        odom = np.column_stack([cx[rr, cc], cy[rr, cc], np.zeros(rr.size)])
        xy = world.odom_to_world().transform_points(odom)[:, :2].astype(np.float64)
        snaps.append(xy)
        snap_xy.append(tuple(world.pose.position[:2]))  # type: ignore[arg-type]
        if xy.size:
            r, c = terrain.nearest_index(xy[:, 0], xy[:, 1])
            totals["lethal"] += xy.shape[0] * cell_m2
            totals["near"] += float((dist[r, c] <= margin_m).sum()) * cell_m2
            totals["tall"] += float((dist_tall[r, c] <= margin_m).sum()) * cell_m2
            totals["veg"] += float((veg[r, c] >= 0).sum()) * cell_m2

    t0 = time.perf_counter()
    log = drive(
        world, arte, world.routes[route], learn=False, max_time_s=max_time_s, on_scan=on_scan
    )
    wall = time.perf_counter() - t0
    arte.close()
    # Recall: the obstacles near the path, each in the snapshot nearest its closest approach.
    path = np.array([p.position[:2] for p in log.poses], np.float64)
    sxy = np.array(snap_xy, np.float64).reshape(-1, 2)
    n_near = n_found = n_strict = 0
    missed: list[dict[str, float]] = []
    for q, rock in enumerate(rocks):
        if rock.height_m <= recall_height_m or not (owner == q).any() or path.size == 0:
            continue
        d = np.hypot(path[:, 0] - rock.x, path[:, 1] - rock.y)
        k = int(np.argmin(d))
        if d[k] > near_path_m or sxy.size == 0:
            continue
        n_near += 1
        gap = np.hypot(sxy[:, 0] - path[k, 0], sxy[:, 1] - path[k, 1])
        nearest = int(np.argmin(gap))

        def lethal_on(s: int, rock: object = rock) -> bool:
            xy = snaps[s]
            d = np.hypot(xy[:, 0] - rock.x, xy[:, 1] - rock.y)  # type: ignore[attr-defined]
            return bool(xy.size) and bool((d <= 1.2 * rock.radius_m + res).any())  # type: ignore[attr-defined]

        window = [int(s) for s in np.flatnonzero(gap <= recall_window_m)] or [nearest]
        n_strict += lethal_on(nearest)
        if any(lethal_on(s) for s in window):
            n_found += 1
        else:
            missed.append(
                {
                    "x": round(rock.x, 2),
                    "y": round(rock.y, 2),
                    "radius_m": round(rock.radius_m, 3),
                    "height_m": round(rock.height_m, 3),
                    "closest_m": round(float(d[k]), 2),
                }
            )
    timings = arte.timings
    return RunResult(
        env=env,
        seed=seed,
        route=route,
        constraint=cfg.map.constraint,
        reason=log.reason,
        sim_time_s=round(log.sim_time_s, 2),
        wall_s=round(wall, 1),
        scans=arte.scans,
        snapshots=len(snaps),
        lethal_m2=round(totals["lethal"], 4),
        near_obstacle_m2=round(totals["near"], 4),
        near_tall_m2=round(totals["tall"], 4),
        on_vegetation_m2=round(totals["veg"], 4),
        obstacles_near_path=n_near,
        obstacles_detected=n_found,
        obstacles_detected_strict=n_strict,
        missed=missed,
        map_insert_ms=round(timings["map_insert"].mean, 3),
        map_layers_ms=round(timings["map_layers"].mean, 3),
    )


@dataclass(slots=True)
class ConstraintStudy:
    """The study on the sweep engine (`arte.sweep.Study`): its store
    `<out>/runs/`, its report in `out`; `say` gets one line per finished run."""

    out: Path
    command: str = ""
    say: Callable[[str], None] | None = None

    def prepare(self, specs: Sequence[CMSpec]) -> None:
        """Nothing beyond the specs: `study_specs` checks every env, route, seed and map
        setting when it builds them."""

    def store(self) -> ResultStore:
        return ResultStore(self.out / "runs", version=RESULT_VERSION, check=check_record)

    def run_fn(self) -> Callable[[CMSpec], Result]:
        return run_spec

    def label(self, spec: CMSpec, record: Result) -> str:
        r = RunResult.from_json(record)
        line = (
            f"{r.env} seed {r.seed} {r.route}: precision {r.precision:.3f}, recall "
            f"{r.obstacles_detected}/{r.obstacles_near_path}, {r.reason}, {r.wall_s:.0f} s"
        )
        if self.say is not None:
            self.say(line)
        return line

    def write_report(self, standing: Standing) -> None:
        results = [RunResult.from_json(standing.results[k]) for k in standing.keys
                   if k in standing.results]  # fmt: skip
        write_report(results, self.out, self.command, standing)
