"""The main demo: ARTE learns env2's shift in the simulator (the paper's Fig. 5, for env2).

1. A scripted drive roams env2's offline condition and collects N self-supervised samples; the
   C_r bins and the Off model are fitted on them.
2. A drive through env2's online condition (after rain: milder) runs ARTE (ERU), which starts
   from the Off model and keeps learning.
3. Both models are evaluated on the C_n of everything the robot saw online (a global map fed
   with the same scans), and against the true felt cost that a probe measures by driving the
   robot across sample places in a copy of the world (something the paper could not do).

Everything lands in the output folder: the costmaps side by side, the learning curve, and a
report (Markdown + JSON).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_text
from arte.costmap.build import CostmapConfig, mean_costmap, model_costmap
from arte.costmap.types import Costmap
from arte.experiments.drive import (
    ROAM_GOAL_RADIUS_M,
    collect_offline,
    drive,
    roam_path,
    robot_geometry,
)
from arte.mapping.config import GridMapConfig
from arte.mapping.gridmap import GridMap
from arte.pipeline.arte import Arte, make_model, train_offline
from arte.pipeline.config import ArteConfig
from arte.supervision.cost import felt_cost

Progress = Callable[[str, float, float], None]
"""progress(stage, done, total)"""


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo wrote its outputs and its headline figures."""

    out_dir: Path
    report: dict[str, object]


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return math.nan
    ra = np.argsort(np.argsort(a[ok])).astype(float)
    rb = np.argsort(np.argsort(b[ok])).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _probe_places(
    world: object, n_per_band: int, rng: np.random.Generator, bands: tuple[str, ...]
) -> np.ndarray:
    """Places along reference routes (where the robot drove), for the probe."""
    pts = []
    for name in bands:
        route = np.asarray(world.routes[name])  # type: ignore[attr-defined]
        seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        for s in rng.uniform(0.15, 0.85, n_per_band) * cum[-1]:
            k = int(np.searchsorted(cum, s, side="right") - 1)
            k = min(k, len(route) - 2)
            t = (s - cum[k]) / max(seg[k], 1e-9)
            pts.append(route[k] + t * (route[k + 1] - route[k]))
    return np.asarray(pts)


def run_demo(
    out_dir: str | Path,
    env: str = "env2",
    offline_samples: int = 500,
    online_samples: int = 300,
    probe_points: int = 8,
    seed: int = 0,
    progress: Progress | None = None,
) -> DemoResult:
    """Run the demo (see the module docstring); returns the report."""
    from arte.sim import make_world
    from arte.sim.preview import draw_preview
    from arte.sim.probe import felt_cost_map

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    say = progress or (lambda stage, done, total: None)
    base_cfg = ArteConfig(seed=seed)

    # 1. Offline data and the Off model.
    say("offline drive", 0, offline_samples)
    data, _ = collect_offline(
        env,
        offline_samples,
        seed,
        base_cfg,
        progress=lambda n: say("offline drive", n, offline_samples),
    )
    say("training Off", 0, base_cfg.offline.epochs)
    off = train_offline(data, base_cfg, progress=lambda e, n: say("training Off", e, n))

    # 2. Online drive with ERU.
    world = make_world(env, "online", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    geo = robot_geometry(world)
    cfg = replace(base_cfg, method="eru", supervision=replace(base_cfg.supervision, robot=geo))
    arte = Arte(cfg, off, robot=geo)
    hx, hy = world.terrain.half_extent_m
    global_map = GridMap(GridMapConfig(size_m=2 * max(hx, hy)), center_xy=(0.0, 0.0))
    say("online drive (ERU)", 0, online_samples)
    path = roam_path(world)
    log = drive(
        world, arte, path, max_samples=online_samples,
        progress=lambda n: say("online drive (ERU)", n, online_samples),
        on_scan=lambda pc: global_map.insert(pc),
    )  # fmt: skip
    online = arte.recent_samples(arte.samples_seen)

    # 3. Costmaps of everything seen online, by the Off model, ARTE and the Mean rule.
    lay = global_map.layers()
    cn, known, lethal = global_map.nature_cost(lay), lay.known, global_map.constraint_mask(lay)
    ccfg = CostmapConfig()
    off_model = make_model(cfg)
    off_model.load_state_dict(off.model_state)
    assert arte.model is not None
    costmaps: dict[str, Costmap] = {
        "Off": model_costmap(off_model, cn, known, lethal, lay.spec, ccfg),
        "ARTE (ERU)": model_costmap(arte.model, cn, known, lethal, lay.spec, ccfg),
        "Mean": mean_costmap(cn, known, lethal, lay.spec, ccfg),
    }

    # Ground truth at sample places: the felt cost C_r, measured by driving across them.
    rng = np.random.default_rng(seed)
    places = _probe_places(world, probe_points, rng, ("direct", "north"))
    say("probing the truth", 0, len(places))
    truth = felt_cost_map(
        env, "online", places, seed, measure=lambda imu: felt_cost(imu, cfg.supervision.felt),
        progress=lambda d, n: say("probing the truth", d, n),
    )  # fmt: skip
    scores: dict[str, float] = {}
    errors: dict[str, float] = {}
    truth_f = np.asarray(truth, float)
    ok_truth = np.isfinite(truth_f)
    # The truth on the costmap's scale: its class under the Off model's bins, over K - 1.
    truth_level = np.full(truth_f.shape, np.nan)
    truth_level[ok_truth] = off.bins.classify(truth_f[ok_truth]) / (off.bins.k - 1)
    for name, cm in costmaps.items():
        pred = cm.cost_at(places, unknown_cost=math.nan)
        pred = np.where(np.isinf(pred), np.nan, pred)
        scores[name] = _spearman(pred, truth_f)
        both = np.isfinite(pred) & np.isfinite(truth_level)
        errors[name] = (
            float(np.abs(pred[both] - truth_level[both]).mean()) if both.any() else math.nan
        )

    # Pictures.
    from arte.experiments.figures import demo_figures

    draw_preview(make_world(env, "offline", seed), out / "env_offline.png")
    draw_preview(world, out / "env_online.png")
    images = demo_figures(
        out, env, costmaps, log, off, data, online, places, truth, scores,
        [p.position[:2] for p in log.poses],
    )  # fmt: skip

    wall = time.perf_counter() - t_start
    off_costs = np.array([s.cost for s in data])
    on_costs = np.array([s.cost for s in online])
    p95 = arte.stage_percentiles(95.0)
    report: dict[str, object] = {
        "env": env,
        "seed": seed,
        "offline_samples": len(data),
        "online_samples": len(online),
        "learning_steps": len(arte.steps),
        "offline_mean_cost": float(off_costs.mean()) if off_costs.size else math.nan,
        "online_mean_cost": float(on_costs.mean()) if on_costs.size else math.nan,
        "off_final_loss": off.losses[-1],
        "eru_first_losses": [float(v) for v in log.losses[:10]],
        "eru_last_losses": [float(v) for v in log.losses[-10:]],
        "spearman_vs_truth": scores,
        "mae_vs_truth": errors,
        "probe_places_scored": int(np.isfinite(truth_level).sum()),
        "probe_places": len(places),
        "mean_costmap_cost": {k: float(cm.cost[~cm.unknown].mean()) for k, cm in costmaps.items()},
        "drops": {k: v for k, v in arte.generator.stats.items() if k.startswith("drop_")},
        "cycle_p95_ms": p95,
        "sim_time_s": log.sim_time_s,
        "wall_s": wall,
        "images": [str(p.name) for p in images],
    }
    atomic_write_text(out / "report.json", json.dumps(report, indent=2))
    atomic_write_text(out / "report.md", _markdown(report))
    return DemoResult(out, report)


def _markdown(r: dict[str, object]) -> str:
    scores = r["spearman_vs_truth"]
    assert isinstance(scores, dict)
    lines = [
        f"# ARTE demo: {r['env']} (seed {r['seed']})",
        "",
        f"Offline: {r['offline_samples']} samples from a scripted roam of the offline condition; "
        f"mean felt cost C_r {r['offline_mean_cost']:.3f}. Online (after the change): "
        f"{r['online_samples']} samples, mean C_r {r['online_mean_cost']:.3f}, "
        f"{r['learning_steps']} ERU steps.",
        "",
        "Each costmap against the true felt cost that the probe measured by driving across "
        f"{r['probe_places']} places on the routes driven online: the mean absolute error "
        "against the truth's class (under the offline bins, scaled to [0, 1]; the Mean rule has "
        "no such scale and is shown for reference) and the Spearman rank correlation:",
        "",
        "| costmap | MAE vs truth | Spearman vs truth | mean cost |",
        "|---|---|---|---|",
    ]
    mc = r["mean_costmap_cost"]
    mae = r["mae_vs_truth"]
    assert isinstance(mc, dict) and isinstance(mae, dict)
    for k, v in scores.items():
        lines.append(f"| {k} | {mae[k]:.3f} | {v:.2f} | {mc[k]:.3f} |")
    lines += [
        "",
        f"Simulated {r['sim_time_s']:.0f} s in {r['wall_s']:.0f} s of wall time. "
        f"Cycle p95 per stage (ms): "
        + ", ".join(f"{k} {v:.1f}" for k, v in dict(r["cycle_p95_ms"]).items()),  # type: ignore[call-overload]
        "",
        "Pictures: " + ", ".join(str(x) for x in r["images"]),  # type: ignore[attr-defined]
        "",
    ]
    return "\n".join(lines)
