"""The main demo (`make demo`): in env1 after the rain, the Off model and ARTE each drive from
start to goal. The rain washed the fines out of env1's gravel road: it looks as before to the
LiDAR but now feels the worst, so a robot that has learned this should leave the road for a
detour band, and one that has not should not.

It is one trial of the Table II study (`arte.experiments.table2`, docs/table2.md), short:

1. two scripted tours, one of env1's offline condition and one of its online condition (after
   the change), collect the self-supervised samples (C_r felt while the wheels cross the
   patches the LiDAR saw, and the far views of the same places); the probe measures the felt
   cost at `places` places chosen before any model ran (the truth, which only scores). The
   three run in parallel processes and are cached. 500 samples a tour (the paper's): the tour
   drives the north detour, the road and the south detour in turn, so the online tour ARTE
   learns from covers every band the report prices (250 ended on the road);
2. the Off model learns the offline tour; ARTE starts from it and learns the online tour with
   ERU, one sample per cycle as the live loop does;
3. both drive env1's online world from its start to its goal at the same time (one process
   each): RRTx plans on the costmap the method makes, MPPI tracks, ARTE keeps learning. Both
   start from the map of the online tour (`runners.prior_map`, Table II's `--prior tour`:
   every scan of that tour, priced by the drive's own model), so each plans against the whole
   stretch ahead and not only against what its local map has seen;
4. the report (`report.md`, `report.json`) answers whether the routes and the PMI differ: the
   band each drive took and why, from the measurement: what each planner map says the road,
   the strips beside it and the detours cost, and the planner's functional ∫ (1 + w·c) ds on
   that map of the driven path, of the road's straight line and of the map's own optimum
   (`table2.routes.route_costs`);
   the PMI table (the paper's Table II for one env and one trial) with a block-bootstrap 95 %
   interval of PMI-abs-Top5% z per drive (`metrics.pmi.pmi_interval`); the drive's success,
   time and path length; the costmaps against the probe's truth with bootstrap 95 %
   intervals; and `fig5_<env>.png`: the trajectories on the final costmaps with the
   constraint map; `env_offline.png` and `env_online.png` draw the two conditions.

The run records are those of the study (`runs/<key>.json`, `maps/`), so `arte experiment
table2 --out <out>` can extend them, and `table2.md` is written beside the report.
"""

from __future__ import annotations

import math
import multiprocessing
import queue
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arte.core.errors import ConfigError
from arte.core.io import atomic_write_json, atomic_write_text
from arte.experiments.table2 import (
    PMI_LABELS,
    PMI_METRICS,
    Table2Spec,
    run_table2,
    store,
    write_table2,
)
from arte.metrics.pmi import COMPONENTS
from arte.pipeline.config import ArteConfig
from arte.runners.samples import cache_path, collect_one
from arte.runners.tour import robot_geometry
from arte.runners.truth import cached_truth

Progress = Callable[[str, float, float], None]
"""progress(stage, done, total)"""

DEMO_METHODS = ("off", "eru")
LABELS = {"off": "Off", "eru": "ARTE (ERU)"}


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo wrote its outputs and its headline figures."""

    out_dir: Path
    report: dict[str, Any]


def _truth(env: str, seed: int, places: int, cache_dir: str) -> int:
    from arte.sim import make_world  # the simulator (MuJoCo): only to build a world

    cfg = ArteConfig(robot=robot_geometry(make_world(env, "online", seed)))
    return len(cached_truth(env, seed, places, cfg, cache_dir)[2])


def _drive(spec: Table2Spec, events: Any) -> dict[str, Any]:
    def progress(stage: str, done: float, total: float) -> None:
        events.put((spec.method, stage, done, total))

    return run_table2(spec, progress)


def run_demo(
    out_dir: str | Path,
    env: str = "env1",
    samples: int = 500,
    max_time_s: float = 90.0,
    places: int = 60,
    seed: int = 0,
    workers: int = 2,
    cache_dir: str | Path = "runs/cache",
    n_boot: int = 2000,
    progress: Progress | None = None,
    command: str = "arte demo",
) -> DemoResult:
    """Run the demo (see the module docstring); returns the report. `samples`: the size of
    each tour (the Off model's samples and ARTE's online samples); `workers`: processes (the
    tours and the drives run in parallel when 2 or more)."""
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    specs = [
        Table2Spec(
            env,
            m,
            seed,
            offline_samples=samples,
            online_samples=samples,
            set_size=samples,
            max_time_s=max_time_s,
            places=places,
            n_boot=n_boot,
            heldout=False,
            prior="tour",
            cache_dir=str(cache),
            out_dir=str(out),
        )
        for m in DEMO_METHODS
    ]
    say = progress or (lambda stage, done, total: None)
    ctx = multiprocessing.get_context("spawn")
    walls: dict[str, float] = {}

    # 1. the tours and the truth, in parallel
    tours = [
        (env, cond, seed, samples, str(cache_path(cache, env, cond, seed, samples)))
        for cond in ("offline", "online")
    ]
    todo = [t for t in tours if not Path(t[4]).is_file()]
    with ProcessPoolExecutor(min(workers, 3), mp_context=ctx) as pool:
        jobs: list[Future[Any]] = [pool.submit(collect_one, t) for t in todo]
        jobs.append(pool.submit(_truth, env, seed, places, str(cache)))
        _wait(jobs, lambda k: say("tours and truth", k, len(jobs)))
    walls["tours_and_truth"] = time.perf_counter() - t_start

    # 2.-3. learn, then drive, one process per method
    results: dict[str, dict[str, Any]] = {}
    rs = store(out)
    t_drive = time.perf_counter()
    with ctx.Manager() as manager:
        events = manager.Queue()
        with ProcessPoolExecutor(min(workers, len(specs)), mp_context=ctx) as pool:
            futures = {s.method: pool.submit(_drive, s, events) for s in specs}
            while not all(f.done() for f in futures.values()):
                _drain(events, say)
                time.sleep(0.2)
            _drain(events, say)
            for s in specs:
                record = futures[s.method].result()
                results[s.key()] = rs.save(s, record)
    walls["drives"] = time.perf_counter() - t_drive
    write_table2(results, out, specs, command=command)
    from arte.sim import make_world
    from arte.sim.preview import draw_preview

    for cond in ("offline", "online"):
        draw_preview(make_world(env, cond, seed), out / f"env_{cond}.png")
    walls["total"] = time.perf_counter() - t_start
    report = _report(specs, results, walls, command, out)
    # a statistic of a ride may be undefined (a Spearman of a constant map is NaN): null
    atomic_write_json(out / "report.json", report, indent=2, nan_as_null=True)
    atomic_write_text(out / "report.md", _markdown(report))
    return DemoResult(out, report)


def _wait(jobs: Sequence[Future[Any]], tick: Callable[[int], None]) -> None:
    tick(0)
    for done, f in enumerate(jobs, 1):
        f.result()  # re-raises a failed job's error
        tick(done)


def _drain(events: Any, say: Progress) -> None:
    while True:
        try:
            method, stage, done, total = events.get_nowait()
        except queue.Empty:
            return
        name = {"online": "learning the online tour", "drive": "driving (simulated s)"}[stage]
        say(f"{LABELS.get(method, method)}: {name}", done, total)


def _f(v: Any, fmt: str = ".2f") -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "—"
    return format(x, fmt) if math.isfinite(x) else "—"


def _iv(d: Mapping[str, Any]) -> str:
    return f"{_f(d.get('estimate'))} [{_f(d.get('low'))}, {_f(d.get('high'))}]"


def _route_costs(out: Path, record: Mapping[str, Any]) -> dict[str, Any]:
    """`route_costs` of a run's planner map (its `maps/<key>.npz`); {} without one."""
    import numpy as np

    from arte.core.costmap import read_costmap
    from arte.core.types import Pose
    from arte.experiments.table2.routes import route_costs

    maps = record.get("maps")
    if not maps or not (out / maps).is_file():
        return {}
    with np.load(out / maps) as z:
        x, y, yaw = (float(v) for v in z["odom_to_world"])
        o2w = Pose.from_xyz_rpy(x, y, 0.0, yaw_rad=yaw)
        return route_costs(read_costmap(z, "planner"), o2w, z["odom_xy"])


def _report(
    specs: Sequence[Any],
    results: Mapping[str, Mapping[str, Any]],
    walls: Mapping[str, float],
    command: str,
    out: Path | None = None,
) -> dict[str, Any]:
    s0 = specs[0]
    by = {s.method: results[s.key()] for s in specs}
    runs = {}
    for m, r in by.items():
        cm = r["costmap"]
        runs[m] = {
            "label": LABELS[m],
            "success": r["success"],
            "reason": r["reason"],
            "time_s": r["time_s"],
            "path_length_m": r["path_length_m"],
            "goal_distance_m": r["goal_distance_m"],
            "samples_learned_driving": r["samples_learned_driving"],
            "learning_steps": r["learning_steps"],
            "pmi": r["pmi"],
            "pmi_interval": r.get("pmi_interval", {}),
            "route": r.get("route", {}),
            "band_costs": r.get("band_costs", {}),
            "route_costs": _route_costs(out, r) if out is not None else {},
            "costmap": {
                k: {
                    x: cm[k][x]
                    for x in (
                        "spearman",
                        "mae",
                        "n",
                        "n_unknown",
                        "n_lethal_truth",
                        "n_lethal_pred",
                    )
                }
                for k in ("final", "planner")
            },
            "accuracy_on_learned": r["accuracy"]["after_run"],
        }
    return {
        "env": s0.env,
        "seed": s0.trial,
        "samples": s0.set_size,
        "max_time_s": s0.max_time_s,
        "places": s0.places,
        "runs": runs,
        "wall_s": {k: round(v, 1) for k, v in walls.items()},
        "figure": f"fig5_{s0.env}.png",
        "command": command,
    }


BAND_LABELS = (
    ("direct", "the road"),
    ("north of the road", "the strip north of the road"),
    ("south of the road", "the strip south of the road"),
    ("north", "the north detour"),
    ("south", "the south detour"),
)
"""The planner map's bands the report prices (`table2.routes.BAND_RECTS`) and their names."""


def _why(label: str, run: Mapping[str, Any]) -> str:
    """One sentence, from the run's own measurements: the band it drove and what its planner
    map said of the routes."""
    band = str(run["route"].get("band", "none"))
    costs = run["band_costs"].get("planner", {})
    rc = run.get("route_costs") or {}
    road = costs.get("direct")
    others = {n: costs.get(k) for k, n in BAND_LABELS[1:] if costs.get(k) is not None}
    text = f"{label} drove {band if band != 'road' else 'the road'}."
    if road is not None and others:
        cheap, c = min(others.items(), key=lambda kv: kv[1])
        dearer = "the road dearer" if road > c else "the road no dearer"
        text += (
            f" Its planner map prices the road at {road:.2f} against {c:.2f} on {cheap}, the "
            f"cheapest band beside or around it ({dearer} by {abs(road - c):.2f})."
        )
    if rc:
        opt_band = rc.get("optimum_band", "none")
        text += (
            f" On that map the planner's functional ∫ (1 + w·c) ds of the driven path is "
            f"{_f(rc.get('driven'), '.0f')}, of the road's straight line {_f(rc.get('road'), '.0f')},"
            f" and the map's own optimum ({_f(rc.get('optimum'), '.0f')}) keeps to {opt_band}: "
        )
        driven_band = "road" if band == "road" else band
        if opt_band == driven_band:
            text += "the drive took the route its map prefers."
        else:
            text += (
                "by the end the map preferred another route than the one driven (the robot "
                "chose with what it had seen then)."
            )
    return text


def _route_lines(runs: Mapping[str, Any], ms: Sequence[str]) -> list[str]:
    """The routes: the band each drive kept to, what its planner map says the bands cost, the
    functional of the paths, and why, from those numbers."""
    bands = [str(runs[m]["route"].get("band", "—")) for m in ms]
    lines = [
        "## The routes",
        "",
        "| | " + " | ".join(runs[m]["label"] for m in ms) + " |",
        "|---|" + "---|" * len(ms),
        "| band driven (over abs(x) <= 10 m) | " + " | ".join(bands) + " |",
    ]
    for band, name in BAND_LABELS:
        cells = [_f(runs[m]["band_costs"].get("planner", {}).get(band), ".2f") for m in ms]
        lines.append(f"| planner map's mean cost on {name} | " + " | ".join(cells) + " |")
    for key, name in (
        ("driven", "the driven path"),
        ("road", "the road's straight line"),
        ("optimum", "the map's optimum"),
    ):
        cells = [_f((runs[m].get("route_costs") or {}).get(key), ".0f") for m in ms]
        lines.append(f"| ∫ (1 + w·c) ds of {name} | " + " | ".join(cells) + " |")
    lines.append(
        "| the optimum keeps to | "
        + " | ".join(str((runs[m].get("route_costs") or {}).get("optimum_band", "—")) for m in ms)
        + " |"
    )
    differ = len(set(bands)) > 1
    lines += [
        "",
        f"**Do the routes differ?** {'Yes' if differ else 'No'}. "
        + " ".join(_why(runs[m]["label"], runs[m]) for m in ms),
        "",
        "The functional is the planner's objective on each method's final planner map "
        "(w = 10, the unknown rule and the inflation: docs/planning.md); the planner chose "
        "with the map it had at each moment, so a route that ended dearer than the map's "
        "optimum was the best by an earlier map.",
        "",
    ]
    return lines


def _markdown(r: Mapping[str, Any]) -> str:
    runs = r["runs"]
    ms = list(runs)
    head = "| | " + " | ".join(runs[m]["label"] for m in ms) + " |"
    sep = "|---|" + "---|" * len(ms)
    lines = [
        f"# ARTE demo: Off and ARTE drive {r['env']} from start to goal (seed {r['seed']})",
        "",
        f"`{r['command']}`, {r['wall_s']['total']:.0f} s of wall time (tours and truth "
        f"{r['wall_s']['tours_and_truth']:.0f} s, drives {r['wall_s']['drives']:.0f} s).",
        "",
        f"The Off model learned {r['samples']} samples of a tour of the offline condition; "
        f"ARTE (ERU) started from it and learned {r['samples']} samples of a tour of the online "
        "condition (after the change), then both drove the online world from its start to its "
        f"goal (RRTx + MPPI, at most {r['max_time_s']:g} simulated s), ARTE learning on. "
        "Both started from the map of the online tour, priced by their own model (ARTE's as "
        "it learned), so each planned against the whole stretch ahead.",
        "",
        "## The drive",
        "",
        head,
        sep,
        "| ending | "
        + " | ".join(
            "reached the goal" if runs[m]["success"] else str(runs[m]["reason"]) for m in ms
        )
        + " |",
        "| time s | " + " | ".join(_f(runs[m]["time_s"], ".1f") for m in ms) + " |",
        "| path length m | " + " | ".join(_f(runs[m]["path_length_m"], ".1f") for m in ms) + " |",
        "| distance left to the goal m | "
        + " | ".join(_f(runs[m]["goal_distance_m"], ".1f") for m in ms)
        + " |",
        "| samples learned while driving | "
        + " | ".join(
            str(runs[m]["samples_learned_driving"]) if m != "off" else "— (frozen)" for m in ms
        )
        + " |",
        "",
        *_route_lines(runs, ms),
        "## PMI over the drive (the paper's Table II; lower is better)",
        "",
        head,
        sep,
    ]
    for metric in PMI_METRICS:
        for c in COMPONENTS:
            cells = [_f(runs[m]["pmi"].get(metric, {}).get(c), ".3f") for m in ms]
            lines.append(f"| {PMI_LABELS[metric]} {c} | " + " | ".join(cells) + " |")
    ivs = [runs[m]["pmi_interval"].get("top5_z") for m in ms]
    lines.append(
        "| PMI-abs-Top5% z, 95 % interval | "
        + " | ".join(f"[{iv[1]:.3f}, {iv[2]:.3f}]" if iv else "—" for iv in ivs)
        + " |"
    )
    if len(ms) == 2 and all(ivs):
        a, b = ivs
        assert a is not None and b is not None
        apart = a[2] < b[1] or b[2] < a[1]
        lines += [
            "",
            f"**Does the PMI differ?** {runs[ms[1]]['label']} − {runs[ms[0]]['label']} on "
            f"PMI-abs-Top5% z: {b[0] - a[0]:+.3f}; the two rides' intervals "
            + ("do not overlap." if apart else "overlap: one ride each cannot tell them apart.")
            + " The interval is a moving-block bootstrap over each ride (5 s blocks); the "
            "study over trials is `arte experiment table2`.",
        ]
    lines += [
        "",
        "PMI covers the whole drive, a timeout included: compare it with the ending above.",
        "",
        "## The costmap against the truth",
        "",
        f"At {r['places']} places chosen before any model ran, the probe's felt cost C_r (on the "
        "Off model's class scale) against each costmap: Spearman (higher is better) and MAE "
        "(lower is better) with bootstrap 95 % intervals; lethal places score as the top cost, "
        "places the map never saw are counted as unknown.",
        "",
        "| method | costmap | Spearman [95 % CI] | MAE [95 % CI] | n (lethal truth/pred, "
        "unknown) |",
        "|---|---|---|---|---|",
    ]
    for m in ms:
        for k, name in (("final", "final model, all seen"), ("planner", "the planner's")):
            c = runs[m]["costmap"][k]
            lines.append(
                f"| {runs[m]['label']} | {name} | {_iv(c['spearman'])} | {_iv(c['mae'])} | "
                f"{c['n']} ({c['n_lethal_truth']}/{c['n_lethal_pred']}, {c['n_unknown']}) |"
            )
    lines += [
        "",
        f"![trajectories on the costmaps]({r['figure']})",
        "",
        "The two conditions (`env_offline.png`, `env_online.png`: ground types, hidden stones, "
        "the routes; left what the LiDAR sees, right what it does not):",
        "",
        "![offline](env_offline.png) ![online](env_online.png)",
        "",
        f"`{r['figure']}`: each method's final costmap over everything it saw, the constraint map "
        "(violet) and the driven trajectory. One trial is an example, not a result: the study "
        "over trials and envs is `arte experiment table2` (docs/table2.md); `table2.md` here is "
        "its report for these two runs.",
        "",
    ]
    return "\n".join(lines)


__all__ = ["DEMO_METHODS", "DemoResult", "run_demo"]
