"""The constraint map against the simulator's truth: does it tell vegetation from rock?

Each run drives one route of one environment (scripted pure pursuit on the true pose, as the
offline collection does) through ARTE's own loop (`Arte.process`: odometry, the scan in the
LiDAR frame, the extrinsic; footprint supervision on the odometry pose), and every
`snapshot_every`-th scan it takes the map's lethal mask into the world frame. Only the scoring
reads the truth (the terrain's rocks and vegetation, `odom_to_world`); nothing of it feeds the
map.

- **Obstacle**: a rock at least `obstacle_height_m` tall (0.2 m: the Husky's wheels climb about
  0.2 m and its body clears 0.13 m; every rock of the rock fields is 0.2-0.5 m, the trail
  stones 3-7 cm are not obstacles). Its footprint is the terrain's rock nodes (height above
  the ground > 3 cm) within 1.2 radii of its centre (the dome's outer support).
- **Precision**: of all lethal area, summed over the snapshots, the fraction whose cell centre
  lies within `margin_m` (0.3 m) of an obstacle's footprint. Also reported against the rocks
  taller than `recall_height_m` only (`precision_tall`: a 0.2-0.25 m rock counts as free).
- **Recall**: of the rocks taller than `recall_height_m` (the lethal height, 0.25 m: those the
  map is meant to mark) whose centre lies within `near_path_m` (5 m) of the driven path, the
  fraction with a lethal cell on their footprint (grown by one cell, 5 cm) in a snapshot taken
  within `recall_window_m` (1 m, about 1 s of driving) of the robot's closest approach. (The
  snapshot nearest the closest approach alone, `recall_strict`, misses rocks beside the start:
  there the map is half a second old.)

`run_study` runs envs x seeds x routes on the sweep engine (`arte.sweep`): one
record per run, `<out>/runs/<key>.json`, written atomically as it finishes; a rerun reuses the
finished runs of the same key and identity (every setting: `CMSpec`); every spec is checked
(an unknown env or route, a bad seed or map setting) before anything runs or is written; and
`<out>/constraint_map.json` and `.md` are rewritten before the first run, after each and at
the end, so an interrupted study's report names the runs it lacks (`arte experiment
constraint-map`, docs/constraint_map.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from arte.core.errors import ConfigError, InputError
from arte.core.io import atomic_write_text
from arte.core.limits import check_number, check_seed
from arte.core.types import PointCloud
from arte.mapping.config import GridMapConfig
from arte.pipeline.arte import Arte
from arte.pipeline.config import ArteConfig
from arte.runners.tour import drive, robot_geometry
from arte.sweep import Result, ResultStore, Standing
from arte.sweep import run_study as run_on_engine

RESULT_VERSION = 1

ROCK_NODE_M = 0.03
"""A terrain node belongs to a rock where the rock stands this far above the ground."""


class _MapOnly(Arte):
    """ARTE's loop without the costmap (the study reads the map only; the costmap is the
    slowest stage and changes nothing the map holds)."""

    def _refresh_costmap(self) -> None:
        self._dirty = False


@dataclass(slots=True)
class RunResult:
    """One drive's figures (see the module docstring)."""

    env: str
    seed: int
    route: str
    constraint: str
    reason: str | None
    sim_time_s: float
    wall_s: float
    scans: int
    snapshots: int
    lethal_m2: float
    """Lethal area summed over the snapshots."""
    near_obstacle_m2: float
    near_tall_m2: float
    on_vegetation_m2: float
    obstacles_near_path: int
    obstacles_detected: int
    obstacles_detected_strict: int
    missed: list[dict[str, float]] = field(default_factory=list)
    map_insert_ms: float = math.nan
    map_layers_ms: float = math.nan

    @property
    def precision(self) -> float:
        return self.near_obstacle_m2 / self.lethal_m2 if self.lethal_m2 > 0 else math.nan

    @property
    def precision_tall(self) -> float:
        return self.near_tall_m2 / self.lethal_m2 if self.lethal_m2 > 0 else math.nan

    @property
    def recall(self) -> float:
        n = self.obstacles_near_path
        return self.obstacles_detected / n if n else math.nan

    def to_json(self) -> dict[str, object]:
        d = asdict(self)
        d["precision"] = self.precision
        d["precision_tall"] = self.precision_tall
        d["recall"] = self.recall
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> RunResult:
        """What `to_json` wrote (a stored record; its envelope and derived figures ignored).
        TypeError or ValueError for a record that is not one."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in d and n not in ("missed", "map_insert_ms",
                                                                  "map_layers_ms")]  # fmt: skip
        if missing:
            raise ValueError(f"no {', '.join(missing)}")
        r = cls(**{n: d[n] for n in names if n in d})
        for n in ("lethal_m2", "near_obstacle_m2", "near_tall_m2", "on_vegetation_m2"):
            if not isinstance(getattr(r, n), int | float):
                raise ValueError(f"{n} is not a number")
        for n in ("obstacles_near_path", "obstacles_detected", "obstacles_detected_strict",
                  "scans", "snapshots"):  # fmt: skip
            if not isinstance(getattr(r, n), int):
                raise ValueError(f"{n} is not a count")
        if not isinstance(r.missed, list) or not all(isinstance(m, dict) for m in r.missed):
            raise ValueError("missed is not a list of rocks")
        return r


SCORING_DEFAULTS: dict[str, Any] = {
    "condition": "online",
    "snapshot_every": 5,
    "obstacle_height_m": 0.2,
    "recall_height_m": 0.25,
    "margin_m": 0.3,
    "near_path_m": 5.0,
    "recall_window_m": 1.0,
    "max_time_s": 150.0,
}
"""`measure_run`'s settings besides the env, seed, route and map, at their defaults."""


@dataclass(frozen=True, slots=True)
class CMSpec:
    """One run of the study on the sweep engine: `route` of `env`, seed `seed`, the map
    `map_config` (None: ArteConfig's), `measure_run`'s other settings in `scoring` (those
    given: the rest at `SCORING_DEFAULTS`). Checked when made: an unknown env or route, a
    seed out of range, an unknown setting."""

    env: str
    seed: int
    route: str = "direct"
    map_config: GridMapConfig | None = None
    scoring: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        from arte.sim.envs import get_env

        definition = get_env(self.env)
        check_seed("CMSpec", "seed", self.seed)
        routes = dict(definition.routes)
        if self.route not in routes:
            raise InputError(
                f"unknown route {self.route!r} of {self.env}; routes: {', '.join(routes)}"
            )
        for name, value in self.scoring:
            if name not in SCORING_DEFAULTS:
                raise ConfigError(f"CMSpec: unknown setting {name!r}")
            if name == "condition":
                if value not in ("offline", "online"):
                    raise ConfigError(f"CMSpec.condition={value!r}: offline or online")
            elif name == "snapshot_every":
                if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                    raise ConfigError(f"CMSpec.snapshot_every={value!r}: an integer >= 1")
            else:
                check_number("CMSpec", name, value, lo=0.0, lo_open=True)

    @property
    def settings(self) -> dict[str, Any]:
        """`measure_run`'s keyword settings besides env, seed, route and the map."""
        return {**SCORING_DEFAULTS, **dict(self.scoring)}

    @property
    def map(self) -> GridMapConfig:
        return self.map_config or ArteConfig().map

    def identity(self) -> dict[str, Any]:
        """Everything that decides the result: the run, every setting, the whole map config,
        and the environment's parameters (a changed world is another run)."""
        from arte.sim.envs import get_env

        definition = get_env(self.env)
        params = repr(definition.terrain_params(self.settings["condition"]))
        return {
            "env": self.env,
            "seed": self.seed,
            "route": self.route,
            "map": dataclasses.asdict(self.map),
            **self.settings,
            "path": [list(p) for p in dict(definition.routes)[self.route]],
            "world": hashlib.sha256(params.encode()).hexdigest()[:16],
        }

    def key(self) -> str:
        """`cm-<env>-s<seed>-<route>-<rule>`, with a digest of the other settings when any is
        not its default (so two settings never share a file)."""
        base = f"cm-{self.env}-s{self.seed}-{self.route}-{self.map.constraint}"
        rest = {"map": dataclasses.asdict(self.map), **self.settings}
        default = {"map": dataclasses.asdict(replace(ArteConfig().map,
                                                      constraint=self.map.constraint)),
                   **SCORING_DEFAULTS}  # fmt: skip
        if rest == default:
            return base
        digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=repr).encode())
        return f"{base}-{digest.hexdigest()[:10]}"


def run_spec(spec: CMSpec) -> dict[str, Any]:
    """One run of the study (the engine's run function): `measure_run`'s figures as JSON."""
    r = measure_run(spec.env, spec.seed, spec.route, spec.map, **spec.settings)
    return r.to_json()


def check_record(spec: CMSpec, record: dict[str, Any]) -> None:
    """ValueError when a stored record is not a run of `spec` (the engine recomputes it)."""
    r = RunResult.from_json(record)
    if (r.env, r.seed, r.route) != (spec.env, spec.seed, spec.route):
        raise ValueError(f"a run of {r.env} seed {r.seed} {r.route}")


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


def summarise(results: Sequence[RunResult]) -> dict[str, dict[str, float]]:
    """Pooled precision (area) and recall (obstacles) per environment and over all runs."""
    groups: dict[str, list[RunResult]] = {}
    for r in results:
        groups.setdefault(r.env, []).append(r)
        groups.setdefault("all", []).append(r)
    out: dict[str, dict[str, float]] = {}
    for name, rs in groups.items():
        lethal = sum(r.lethal_m2 for r in rs)
        near = sum(r.near_obstacle_m2 for r in rs)
        tall = sum(r.near_tall_m2 for r in rs)
        veg = sum(r.on_vegetation_m2 for r in rs)
        n = sum(r.obstacles_near_path for r in rs)
        found = sum(r.obstacles_detected for r in rs)
        strict = sum(r.obstacles_detected_strict for r in rs)
        out[name] = {
            "runs": len(rs),
            "precision": near / lethal if lethal > 0 else math.nan,
            "precision_tall": tall / lethal if lethal > 0 else math.nan,
            "recall": found / n if n else math.nan,
            "recall_strict": strict / n if n else math.nan,
            "lethal_m2_per_snapshot": lethal / max(1, sum(r.snapshots for r in rs)),
            "on_vegetation": veg / lethal if lethal > 0 else math.nan,
            "obstacles_near_path": n,
            "obstacles_detected": found,
            "obstacles_detected_strict": strict,
            "map_insert_ms": float(np.mean([r.map_insert_ms for r in rs])),
            "map_layers_ms": float(np.mean([r.map_layers_ms for r in rs])),
        }
    return out


def _report(
    results: Sequence[RunResult],
    summary: dict[str, dict[str, float]],
    cmd: str,
    standing: Standing | None = None,
) -> str:
    standing_lines = []
    if standing is not None:
        where = "." if not standing.missing else (
            "; the runs without a result are listed at the end (re-run the command to "
            "complete the study)."
        )  # fmt: skip
        standing_lines = [f"{len(results)} of {len(standing.keys)} runs finished{where}", ""]
    lines = [
        "# Constraint map against the simulator's truth",
        "",
        f"Command: `{cmd}`",
        "",
        *standing_lines,
        "Precision: lethal area within 0.3 m of a rock the robot cannot drive over (>= 0.2 m; "
        "'tall': > 0.25 m only), summed over the snapshots. Recall: rocks taller than 0.25 m "
        "within 5 m of the driven path that are lethal when the robot passes closest. See "
        "docs/constraint_map.md.",
        "",
        "| group | runs | precision | precision (tall) | recall (found / near path) "
        "| recall, nearest snapshot | lethal m² per snapshot | on vegetation | insert ms "
        "| layers ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary.items():
        lines.append(
            f"| {name} | {s['runs']} | {s['precision']:.3f} | {s['precision_tall']:.3f} "
            f"| {s['recall']:.3f} "
            f"({s['obstacles_detected']}/{s['obstacles_near_path']}) "
            f"| {s['recall_strict']:.3f} | {s['lethal_m2_per_snapshot']:.2f} | {s['on_vegetation']:.3f} "
            f"| {s['map_insert_ms']:.2f} | {s['map_layers_ms']:.2f} |"
        )
    lines += [
        "",
        "| env | seed | route | reason | precision | recall | lethal m² | missed rocks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        miss = "; ".join(
            f"({m['x']}, {m['y']}) h {m['height_m']} at {m['closest_m']} m" for m in r.missed
        )
        lines.append(
            f"| {r.env} | {r.seed} | {r.route} | {r.reason} | {r.precision:.3f} | "
            f"{r.recall:.3f} ({r.obstacles_detected}/{r.obstacles_near_path}) | "
            f"{r.lethal_m2:.1f} | {miss or '-'} |"
        )
    if standing is not None and standing.missing:
        lines += ["", *standing.missing_lines()]
    return "\n".join(lines) + "\n"


def study_specs(
    envs: Sequence[str],
    seeds: Sequence[int],
    routes: Sequence[str] = ("direct",),
    map_config: GridMapConfig | None = None,
    **kw: Any,
) -> list[CMSpec]:
    """Every env x seed x route, each checked (ConfigError, InputError) before any runs."""
    scoring = tuple(sorted(kw.items()))
    return [
        CMSpec(env, int(seed), route, map_config, scoring)
        for env in envs
        for seed in seeds
        for route in routes
    ]


def write_report(
    results: Sequence[RunResult], out: Path, cmd: str, standing: Standing | None = None
) -> dict[str, dict[str, float]]:
    """constraint_map.json and .md in `out` (atomically) from the finished runs; `standing`
    names the requested runs without a result. Returns the summary."""
    summary = summarise(results)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "command": cmd,
        **(standing.missing_doc() if standing is not None else {}),
        "summary": summary,
        "runs": [r.to_json() for r in results],
    }
    atomic_write_text(out / "constraint_map.json", json.dumps(doc, indent=1, default=float) + "\n")
    atomic_write_text(out / "constraint_map.md", _report(results, summary, cmd, standing))
    return summary


@dataclass(slots=True)
class ConstraintStudy:
    """The study on the sweep engine (`arte.sweep.Study`): its store
    `<out>/runs/`, its report in `out`; `say` gets one line per finished run."""

    out: Path
    command: str = ""
    say: Callable[[str], None] | None = None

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


def run_study(
    envs: Sequence[str],
    seeds: Sequence[int],
    out: Path | None = None,
    routes: Sequence[str] = ("direct",),
    map_config: GridMapConfig | None = None,
    cmd: str = "",
    progress: Callable[[str], None] | None = print,
    report: Callable[[str], None] | None = None,
    **kw: Any,
) -> tuple[list[RunResult], dict[str, dict[str, float]]]:
    """`measure_run` over envs x seeds x routes on the sweep engine, resumable in `out` (None:
    a temporary folder); returns the runs and their summary. `progress` gets a line per run,
    `report` the engine's messages (default: stderr). Every spec is checked before anything
    runs or is written. Raises `SweepError` at the end if some runs failed (the report lists
    them)."""
    specs = study_specs(envs, seeds, routes, map_config, **kw)
    with tempfile.TemporaryDirectory(prefix="arte-constraint-map-") as tmp:
        folder = Path(out) if out is not None else Path(tmp)
        study = ConstraintStudy(folder, cmd, progress)
        done = run_on_engine(study, specs, progress=False, report=report)
    results = [RunResult.from_json(done[s.key()]) for s in specs if s.key() in done]
    return results, summarise(results)
