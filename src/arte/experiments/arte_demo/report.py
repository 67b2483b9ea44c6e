"""The demo's report (`report.json`, `report.md`) from its two stored runs, typed: the drive,
the routes (the band each drive took, what its planner map says the bands cost, the planner's
functional) and why, the PMI with each ride's interval, the costmaps against the truth."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TypedDict

from arte.core.io import atomic_write_json, atomic_write_text
from arte.experiments.table2 import PMI_LABELS, PMI_METRICS, Table2Spec
from arte.experiments.table2.records import Table2Run
from arte.metrics.pmi import COMPONENTS
from arte.sweep.records import JsonObject, JsonValue, encode, encode_object

DEMO_METHODS = ("off", "eru")
LABELS = {"off": "Off", "eru": "ARTE (ERU)"}

COSTMAP_FIELDS = ("spearman", "mae", "n", "n_unknown", "n_lethal_truth", "n_lethal_pred")
"""What the report keeps of each costmap's score."""


class DemoRun(TypedDict):
    """One drive in the report (from its `Table2Run`, as the records' codec writes it)."""

    label: str
    success: bool
    reason: str
    time_s: float
    path_length_m: float
    goal_distance_m: float
    samples_learned_driving: int
    learning_steps: int
    pmi: dict[str, dict[str, float]]
    pmi_interval: dict[str, tuple[float, ...] | None]
    route: JsonObject
    band_costs: dict[str, dict[str, float | None]]
    route_costs: dict[str, float | str]
    costmap: dict[str, JsonObject]
    accuracy_on_learned: JsonValue


class DemoReport(TypedDict):
    """`report.json`: the demo's settings, its drives by method, its wall times."""

    env: str
    seed: int
    samples: int
    max_time_s: float
    places: int
    runs: dict[str, DemoRun]
    wall_s: dict[str, float]
    figure: str
    command: str


def _f(v: object, fmt: str = ".2f") -> str:
    if not isinstance(v, int | float | str):
        return "—"
    try:
        x = float(v)
    except ValueError:
        return "—"
    return format(x, fmt) if math.isfinite(x) else "—"


def _iv(d: JsonValue) -> str:
    if not isinstance(d, dict):
        return "— [—, —]"
    return f"{_f(d.get('estimate'))} [{_f(d.get('low'))}, {_f(d.get('high'))}]"


def _route_costs(out: Path, run: Table2Run) -> dict[str, float | str]:
    """`route_costs` of a run's planner map (its `maps/<key>.npz`); {} without one."""
    import numpy as np

    from arte.core.costmap import read_costmap
    from arte.core.types import Pose
    from arte.experiments.table2.routes import route_costs

    if not run.maps or not (out / run.maps).is_file():
        return {}
    with np.load(out / run.maps) as z:
        x, y, yaw = (float(v) for v in z["odom_to_world"])
        o2w = Pose.from_xyz_rpy(x, y, 0.0, yaw_rad=yaw)
        return route_costs(read_costmap(z, "planner"), o2w, z["odom_xy"])


def _run(m: str, r: Table2Run, out: Path | None) -> DemoRun:
    """A drive's part of the report, its JSON pieces as the records' codec writes them."""
    cm = {"final": r.costmap.final.score, "planner": r.costmap.planner.score}
    return {
        "label": LABELS[m],
        "success": r.success,
        "reason": r.reason,
        "time_s": r.time_s,
        "path_length_m": r.path_length_m,
        "goal_distance_m": r.goal_distance_m,
        "samples_learned_driving": r.samples_learned_driving,
        "learning_steps": r.learning_steps,
        "pmi": r.pmi,
        "pmi_interval": {} if r.pmi_interval is None else {"top5_z": r.pmi_interval.top5_z},
        "route": {} if r.route is None else encode_object(r.route),
        "band_costs": r.band_costs or {},
        "route_costs": _route_costs(out, r) if out is not None else {},
        "costmap": {k: {x: encode(getattr(sc, x)) for x in COSTMAP_FIELDS} for k, sc in cm.items()},
        "accuracy_on_learned": encode(r.accuracy["after_run"]),
    }


def demo_report(
    specs: Sequence[Table2Spec],
    runs: Mapping[str, Table2Run],
    walls: Mapping[str, float],
    command: str,
    out: Path | None = None,
) -> DemoReport:
    """`report.json` from the runs of `specs` (`runs` by key: every spec's), the wall times
    and the command; `out`: the study's folder, where the planner maps are (None: no route
    costs)."""
    s0 = specs[0]
    return {
        "env": s0.env,
        "seed": s0.trial,
        "samples": s0.set_size,
        "max_time_s": s0.max_time_s,
        "places": s0.places,
        "runs": {s.method: _run(s.method, runs[s.key()], out) for s in specs},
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


def _why(label: str, run: DemoRun) -> str:
    """One sentence, from the run's own measurements: the band it drove and what its planner
    map said of the routes."""
    band = str(run["route"].get("band", "none"))
    costs = run["band_costs"].get("planner", {})
    rc = run["route_costs"]
    road = costs.get("direct")
    others = {n: c for k, n in BAND_LABELS[1:] if (c := costs.get(k)) is not None}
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


def _route_lines(runs: Mapping[str, DemoRun], ms: Sequence[str]) -> list[str]:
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
        cells = [_f(runs[m]["route_costs"].get(key), ".0f") for m in ms]
        lines.append(f"| ∫ (1 + w·c) ds of {name} | " + " | ".join(cells) + " |")
    lines.append(
        "| the optimum keeps to | "
        + " | ".join(str(runs[m]["route_costs"].get("optimum_band", "—")) for m in ms)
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


def _markdown(r: DemoReport) -> str:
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
            sc = runs[m]["costmap"][k]
            lines.append(
                f"| {runs[m]['label']} | {name} | {_iv(sc['spearman'])} | {_iv(sc['mae'])} | "
                f"{sc['n']} ({sc['n_lethal_truth']}/{sc['n_lethal_pred']}, {sc['n_unknown']}) |"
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


def write_demo_report(report: DemoReport, out: Path) -> None:
    """`report.json` and `report.md` in `out`."""
    # a statistic of a ride may be undefined (a Spearman of a constant map is NaN): null
    atomic_write_json(out / "report.json", report, indent=2, nan_as_null=True)
    atomic_write_text(out / "report.md", _markdown(report))


__all__ = ["DEMO_METHODS", "LABELS", "DemoReport", "DemoRun", "demo_report", "write_demo_report"]
