"""The constraint-map study's report: constraint_map.md and .json, and the summary per env
and route."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.constraint_map.spec import RunResult
from arte.sweep import Standing
from arte.sweep.records import dumps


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
    atomic_write_text(out / "constraint_map.json", dumps(doc) + "\n")  # strict: NaN as null
    atomic_write_text(out / "constraint_map.md", _report(results, summary, cmd, standing))
    return summary
