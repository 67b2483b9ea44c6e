"""The main demo: ARTE learns env2's shift in the simulator (the paper's Fig. 5, for env2).

It is one case of `arte evaluate` (the same places, truth, drive and scorer), for the Mean rule,
the Off model and ARTE (ERU):

1. a scripted tour of env2's offline condition collects the self-supervised samples; the C_r
   classes and the Off model are fitted on them;
2. a tour of the online condition (after rain: milder) feeds ARTE, which starts from the Off
   model and keeps learning with ERU; everything in the odometry frame;
3. each costmap (the training footprint, over the map of everything seen online) is scored
   against the felt cost the probe measures at 60 places chosen before any model ran, with
   bootstrap 95 % intervals.

Everything lands in the output folder: the costmaps side by side (`costmaps.png`), the learning
curve, the truth comparison, the scores (`scores.md`, `.json`, `.png`) and a report.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.evaluate import EvalConfig, run_case, score_cases
from arte.experiments.scoring import POOLED, write_report

Progress = Callable[[str, float, float], None]
"""progress(stage, done, total)"""

DEMO_METHODS = ("off", "eru", "mean")
LABELS = {"off": "Off", "eru": "ARTE (ERU)", "mean": "Mean"}


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo wrote its outputs and its headline figures."""

    out_dir: Path
    report: dict[str, object]


def run_demo(
    out_dir: str | Path,
    env: str = "env2",
    offline_samples: int = 500,
    online_samples: int = 300,
    places: int = 60,
    seed: int = 0,
    progress: Progress | None = None,
    cache_dir: str | Path = "runs/cache",
) -> DemoResult:
    """Run the demo (see the module docstring); returns the report."""
    from arte.experiments.figures import demo_figures
    from arte.sim import make_world
    from arte.sim.preview import draw_preview

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    cfg = EvalConfig(
        envs=(env,),
        seeds=(seed,),
        methods=DEMO_METHODS,
        offline_samples=offline_samples,
        online_samples=online_samples,
        places_per_env=places,
        cache_dir=str(cache_dir),
    )
    case = run_case(env, seed, cfg, progress, keep_costmaps=True)
    scores = score_cases([case], cfg)
    notes = [
        f"{places} places of {env} seed {seed}, chosen before any model ran (five strata, half "
        "on and half off the routes); lethal places scored as the top cost.",
        f"Off: {offline_samples} offline samples. ARTE (ERU): the Off model, then "
        f"{case.samples_online} online samples.",
        "Truth: the probe's felt cost C_r, on the class scale of the Off bins (Mean's cost is "
        "the C_n average, not a class: its MAE is not comparable).",
    ]
    paths = write_report(scores, out, f"ARTE demo: {env}, seed {seed}", notes)
    draw_preview(make_world(env, "offline", seed), out / "env_offline.png")
    draw_preview(make_world(env, "online", seed), out / "env_online.png")
    images = demo_figures(out, env, case, {m: LABELS[m] for m in DEMO_METHODS}, scores)
    wall = time.perf_counter() - t_start
    by = {(s.method, s.group): s for s in scores}
    report: dict[str, object] = {
        "env": env,
        "seed": seed,
        "offline_samples": offline_samples,
        "online_samples": case.samples_online,
        "learning_steps": len(case.steps.get("eru", [])),
        "offline_mean_cost": float(np.mean(np.asarray(case.offline_costs))),
        "online_mean_cost": float(np.mean(np.asarray(case.online_costs))),
        "places": places,
        "scores": {m: by[(m, POOLED)].to_json() for m in DEMO_METHODS},
        "sim_time_s": case.drive_s,
        "wall_s": wall,
        "images": [p.name for p in [*images, paths["png"]]],
    }
    atomic_write_text(out / "report.json", json.dumps(report, indent=2))
    atomic_write_text(out / "report.md", _markdown(report, paths["md"].read_text()))
    return DemoResult(out, report)


def _markdown(r: dict[str, object], scores_md: str) -> str:
    lines = [
        f"# ARTE demo: {r['env']} (seed {r['seed']})",
        "",
        f"Offline: {r['offline_samples']} samples from a scripted tour of the offline condition, "
        f"mean felt cost C_r {r['offline_mean_cost']:.3f}. Online (after the change): "
        f"{r['online_samples']} samples, mean C_r {r['online_mean_cost']:.3f}, "
        f"{r['learning_steps']} ERU steps.",
        "",
        "Each costmap against the felt cost the probe measured at the places (Spearman rank "
        "correlation and mean absolute error, bootstrap 95 % intervals):",
        "",
        *scores_md.split("\n")[2:],
        f"Simulated {r['sim_time_s']:.0f} s of online drive; the demo took {r['wall_s']:.0f} s "
        "of wall time.",
        "",
        "Pictures: " + ", ".join(str(x) for x in r["images"]),  # type: ignore[attr-defined]
        "",
    ]
    return "\n".join(lines)
