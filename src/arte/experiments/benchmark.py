"""A check of the benchmark itself, run before any learner (`arte sim benchmark`, issue 30).

Table II can show what adapting buys only where the worlds let it: where the change re-ranks
the routes, where the LiDAR's C_n tells the route bands apart, and where the band order can be
learned from the samples a robot gets. This module measures those, per environment, with the
simulator's truth and the gradient-boosted reference only, never with a learner of the loop:

1. **Bands' felt cost** (`cached_band_truth`): the probe's C_r at `per_band` places on each
   band's route line (x in [-11, 11] m), offline and online; the route each condition's truth
   makes best by the planner's rule (docs/planning.md: a route of length L over cost levels c
   costs L (1 + w c), w = the field's weight; the levels on the seed's C_r bins, fitted on its
   offline tour as the Off model fits them).
2. **The Oracles' drives** (optional, `drives=True`): Table II's Offline Oracle and Oracle runs
   (the same planner, tracker and constraint map, the true class costs of the offline or the
   online world), their routes and PMI-abs-Top5% z; the gain Offline Oracle − Oracle, paired by
   seed, with its standard error.
3. **Band separability** (`separability`): held out by seed, a gradient-boosted classifier on
   the reference's patch features (`reference.patch_features`) telling the road's samples from
   each detour band's: the AUC of the held-out seeds' pooled scores (and the least per seed).
4. **Band order learnable** (`band_order`): the reference (`fit_reference`'s regressor) trained
   on one seed's samples ranks the three bands on the next seed's samples (its median
   prediction per band); a hit when that order is the true one (the probes' band medians).
5. **Reference Spearman** (`reference_spearman`): the reference held out by seed (trained on
   every other seed), Spearman with C_r, per env and condition.
6. **The tours**: every sample set's `TourReport` (which bands it drove; a short tour is
   named, never pooled silently), and optionally the tour driven on more seeds without
   collecting (`tour_check`: the scripted driver on the true pose, the LiDAR off: the same
   path the collection drives, in seconds).

A sample's band comes from its odometry position (the odometry frame's origin is the start
pose, a robot's own convention) with a 1 m margin inside the band's 6 m: what a robot has.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from arte.core.errors import InputError
from arte.core.threads import sharing_cores
from arte.experiments.benchmark_learnability import (
    BAND_Y,
    BANDS,
    band_order,
    reference_spearman,
    sample_bands,
    separability,
)
from arte.metrics.stats import standard_error
from arte.runners.samples import SampleSet, cache_key
from arte.sweep.records import JsonObject

if TYPE_CHECKING:
    from arte.pipeline.config import ArteConfig

PER_BAND = 8
"""Probes per band and seed (each about 0.5 s)."""
BAND_TRUTH_VERSION = 1

TARGETS = {
    "gain_se": 2.0,  # Offline Oracle − Oracle > 0 by this many standard errors
    "routes_differ": 4,  # of 5 trials
    "auc": 0.9,
    "order_hits": 4,  # of 5 held-out seeds
    "spearman": 0.5,
    "tour_complete": 1.0,  # share of tours that drove every band
}


def band_places(seed: int, per_band: int = PER_BAND) -> dict[str, np.ndarray]:
    """{band: (per_band, 2) world places} on each band's route line, from the seed alone."""
    rng = np.random.default_rng([int(seed), 3030])
    out = {}
    for b in BANDS:
        xs = np.linspace(-11.0, 11.0, per_band) + rng.uniform(-0.8, 0.8, per_band)
        ys = BAND_Y[b] + rng.uniform(-0.5, 0.5, per_band)
        out[b] = np.column_stack([xs, ys])
    return out


def cached_band_truth(
    env: str,
    condition: str,
    seed: int,
    config: ArteConfig,
    cache_dir: str | Path,
    per_band: int = PER_BAND,
) -> dict[str, np.ndarray]:
    """{band: (per_band,) felt cost} of `band_places`, probed in the `condition` world of `env`
    / `seed` (`runners.truth.probe_truth`: the label's window and measure), cached as
    `bands<V>-<set key>.npz`."""
    from arte.runners.truth import _cached, _probe_world, probe_truth

    path = Path(cache_dir) / (
        f"bands{BAND_TRUTH_VERSION}-{cache_key(env, condition, seed, per_band)}.npz"
    )

    def make() -> dict[str, np.ndarray]:
        world = _probe_world(env, seed, condition)
        return {b: probe_truth(world, p, config) for b, p in band_places(seed, per_band).items()}

    return _cached(path, lambda z: {b: z[b] for b in BANDS}, make, lambda v: dict(v))


def route_lengths(env: str) -> dict[str, float]:
    """{route: its polyline's length} (envs.py: the road 36 m, the detours 48.4 m)."""
    from arte.sim.envs import get_env

    out = {}
    for name, pts in get_env(env).routes:
        p = np.asarray(pts, np.float64)
        out[name] = float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
    return out


def route_costs(
    levels: Mapping[str, float], lengths: Mapping[str, float], weight: float
) -> dict[str, float]:
    """{route: L (1 + w c)}: the planner's functional of a route over a band of uniform level c
    (docs/planning.md)."""
    return {b: lengths[b] * (1.0 + weight * levels[b]) for b in BANDS}


def _median(v: np.ndarray) -> float:
    f = np.asarray(v, np.float64)
    f = f[~np.isnan(f)]
    return float(np.median(f)) if f.size else math.nan  # +inf probes count (median of them)


def _set_tour(s: SampleSet) -> JsonObject:
    """A sample set's tour report as JSON, with its condition and seed."""
    tour: JsonObject = (
        s.tour.to_json()
        if s.tour is not None
        else {"missing": {"?": "a set from before tour reports"}}
    )
    return {"condition": s.condition, "seed": s.seed, **tour}


def _truth_job(args: tuple[str, str, int, str, int]) -> tuple[str, str, int]:
    from arte.pipeline.config import ArteConfig

    env, cond, seed, cache, per_band = args
    cached_band_truth(env, cond, seed, ArteConfig(), cache, per_band)
    return env, cond, seed


def probe_bands(
    envs: Sequence[str],
    seeds: Sequence[int],
    cache: str | Path,
    per_band: int = PER_BAND,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[tuple[str, str, int], dict[str, np.ndarray]]:
    """`cached_band_truth` of every env x condition x seed (missing ones probed in `workers`
    processes)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from arte.pipeline.config import ArteConfig

    jobs = [(e, c, int(s), str(cache), per_band) for e in envs for c in ("offline", "online")
            for s in seeds]  # fmt: skip
    if workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with sharing_cores(workers), ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            for i, _ in enumerate(pool.map(_truth_job, jobs)):
                if progress is not None:
                    progress(i + 1, len(jobs))
    cfg = ArteConfig()
    out = {}
    for i, (e, c, s, _, _) in enumerate(jobs):
        out[(e, c, s)] = cached_band_truth(e, c, s, cfg, cache, per_band)
        if progress is not None and workers <= 1:
            progress(i + 1, len(jobs))
    return out


def route_table(
    env: str,
    truth: Mapping[tuple[str, str, int], Mapping[str, np.ndarray]],
    sets: Mapping[tuple[str, str, int], SampleSet],
    seeds: Sequence[int],
    weight: float,
    num_classes: int,
) -> list[dict[str, Any]]:
    """Per seed: each band's median felt cost and level in both conditions, each condition's
    best route by the planner's rule, and the online cost of the offline-best route over the
    online-best's (what driving on offline knowledge loses, by the planner's own measure)."""
    from arte.runners.truth import truth_levels
    from arte.supervision.cost import CostBins

    lengths = route_lengths(env)
    rows = []
    for sd in seeds:
        bins = CostBins.fit(sets[(env, "offline", sd)].costs, num_classes)
        row: dict[str, Any] = {"seed": sd}
        for cond in ("offline", "online"):
            felt = {b: _median(truth[(env, cond, sd)][b]) for b in BANDS}
            levels = {b: float(truth_levels(np.array([felt[b]]), bins)[0]) for b in BANDS}
            costs = route_costs(levels, lengths, weight)
            row[cond] = {"felt": felt, "levels": levels, "route_costs": costs,
                         "best": min(costs, key=lambda b: costs[b])}  # fmt: skip
        on = row["online"]["route_costs"]
        row["loss"] = on[row["offline"]["best"]] / on[row["online"]["best"]] - 1.0
        row["reranked"] = row["offline"]["best"] != row["online"]["best"]
        rows.append(row)
    return rows


def oracle_drives(
    envs: Sequence[str],
    seeds: Sequence[int],
    out: str | Path,
    cache: str | Path,
    workers: int = 1,
    heldout: bool = True,
    max_time_s: float = 180.0,
) -> dict[str, dict[int, dict[str, Any]]]:
    """Table II's Offline Oracle and Oracle runs into the Table II store `out` (resumable;
    with `heldout` the keys are Table II's own, so that its rerun reuses them); {env: {seed:
    {"offline-oracle": (route, z, success), "oracle": ...}}}."""
    from arte.experiments.table2 import Table2Study, prepare_cache, study_specs
    from arte.experiments.table2.records import Table2Run
    from arte.experiments.table2.routes import band
    from arte.experiments.table2.spec import OFFLINE_ORACLE, ORACLE
    from arte.sweep import run_study

    specs = study_specs(
        list(seeds), list(envs), [OFFLINE_ORACLE, ORACLE], max_time_s=max_time_s,
        cache_dir=str(cache), heldout=heldout,
    )  # fmt: skip
    prepare_cache(specs, workers)
    results = run_study(Table2Study(Path(out), tuple(specs)), specs, workers, progress=False)
    drives: dict[str, dict[int, dict[str, Any]]] = {}
    for spec in specs:
        rec = results.get(spec.key())
        if rec is None:
            continue
        run = Table2Run.from_json(rec)
        z = run.pmi.get("top5", {}).get("z", math.nan)
        drives.setdefault(spec.env, {}).setdefault(spec.trial, {})[spec.method] = {
            "route": band(run.route), "z": float(z), "success": run.success,
            "reason": run.reason,
        }  # fmt: skip
    return drives


def gain_summary(per_seed: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """Offline Oracle − Oracle on PMI-abs-Top5% z, paired by seed: mean, SE, n, routes that
    differ."""
    from arte.experiments.table2.spec import OFFLINE_ORACLE, ORACLE

    d = [v[OFFLINE_ORACLE]["z"] - v[ORACLE]["z"] for v in per_seed.values()
         if OFFLINE_ORACLE in v and ORACLE in v]  # fmt: skip
    d = [x for x in d if math.isfinite(x)]
    differ = sum(
        1 for v in per_seed.values()
        if OFFLINE_ORACLE in v and ORACLE in v and v[OFFLINE_ORACLE]["route"] != v[ORACLE]["route"]
    )  # fmt: skip
    mean = float(np.mean(d)) if d else math.nan
    se = standard_error(d) if len(d) > 1 else math.nan
    return {"mean": mean, "se": se, "n": len(d), "routes_differ": differ}


def env_checks(env: dict[str, Any]) -> dict[str, bool | None]:
    """Each target of the issue for one env's results (None: not measured)."""
    out: dict[str, bool | None] = {}
    g = env.get("gain")
    if g:
        out["gain > 2 SE"] = bool(g["n"] >= 2 and g["mean"] > TARGETS["gain_se"] * g["se"])
        out["routes differ ≥ 4/5"] = g["routes_differ"] >= round(
            TARGETS["routes_differ"] / 5 * g["n"]
        )
    else:
        out["gain > 2 SE"] = out["routes differ ≥ 4/5"] = None
    out["re-ranked (rule) every seed"] = all(r["reranked"] for r in env["routes"])
    for cond in ("offline", "online"):
        sep = env["separability"][cond]
        out[f"AUC ≥ 0.9 {cond}"] = all(v["auc"] >= TARGETS["auc"] for v in sep.values())
        hits = sum(r["hit"] for r in env["order"][cond])
        need = math.ceil(TARGETS["order_hits"] / 5 * len(env["order"][cond]))
        out[f"order learnable {cond}"] = hits >= need
        sp = [v for v in env["spearman"][cond].values() if math.isfinite(v)]
        out[f"Spearman ≥ 0.5 {cond}"] = bool(sp) and float(np.mean(sp)) >= TARGETS["spearman"]
    tours = env.get("tours", [])
    out["tours complete"] = all(t["complete"] for t in tours) if tours else None
    return out


def run_benchmark(
    envs: Sequence[str],
    seeds: Sequence[int],
    cache: str | Path,
    samples: int = 500,
    per_band: int = PER_BAND,
    workers: int = 1,
    drives_out: str | Path | None = None,
    tour_seeds: Sequence[int] = (),
    heldout: bool = True,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """The check of every env (the module docstring); `drives_out`: the Table II store of the
    Oracles' drives (None: no drives); `tour_seeds`: more seeds whose tour is driven
    (`tour_check`) without collecting. Returns the JSON-ready result."""
    from threadpoolctl import threadpool_limits

    from arte.pipeline.config import ArteConfig
    from arte.planning.field import PlannerConfig
    from arte.runners.samples import collect_sets
    from arte.runners.tour import tour_checks

    seeds = [int(s) for s in seeds]
    if len(seeds) < 2:
        raise InputError("the benchmark check needs at least two seeds (it holds out by seed)")

    def tick(stage: str) -> Callable[[int, int], None]:
        return lambda d, n: progress(stage, d, n) if progress is not None else None

    sets = collect_sets(envs, ("offline", "online"), seeds, samples, cache, workers,
                        tick("collecting the tours"))  # fmt: skip
    truth = probe_bands(envs, seeds, cache, per_band, workers, tick("probing the bands"))
    cfg = ArteConfig()
    weight = PlannerConfig().weight
    drives = (
        oracle_drives(envs, seeds, drives_out, cache, workers, heldout)
        if drives_out is not None
        else {}
    )
    extra_tours = (
        tour_checks(envs, tour_seeds, workers, tick("driving the tours")) if tour_seeds else []
    )
    result: dict[str, Any] = {"seeds": seeds, "samples": samples, "per_band": per_band,
                              "weight": weight, "envs": {}}  # fmt: skip
    with threadpool_limits(max(1, workers)):
        for env in envs:
            e: dict[str, Any] = {"routes": route_table(env, truth, sets, seeds, weight,
                                                       cfg.num_classes)}  # fmt: skip
            e["felt"] = {}
            e["separability"], e["order"], e["spearman"] = {}, {}, {}
            for cond in ("offline", "online"):
                pooled = {
                    b: np.concatenate([truth[(env, cond, s)][b] for s in seeds]) for b in BANDS
                }
                felt = {b: _median(v) for b, v in pooled.items()}
                q = {b: [float(np.nanpercentile(np.where(np.isinf(v), np.nan, v), p))
                         for p in (25, 75)] for b, v in pooled.items()}  # fmt: skip
                order = sorted(BANDS, key=lambda b: felt[b])
                e["felt"][cond] = {"median": felt, "iqr": q, "order": order,
                                   "inf": {b: int(np.isinf(v).sum()) for b, v in pooled.items()}}  # fmt: skip
                by_seed = {s: sets[(env, cond, s)] for s in seeds}
                e["separability"][cond] = separability(by_seed, env)
                e["order"][cond] = band_order(by_seed, env, order)
                e["spearman"][cond] = reference_spearman(by_seed)
            if env in drives:
                e["drives"] = drives[env]
                e["gain"] = gain_summary(drives[env])
            e["sets"] = [_set_tour(sets[(env, c, s)]) for c in ("offline", "online") for s in seeds]
            e["tours"] = [t for t in extra_tours if t["env"] == env]
            e["checks"] = env_checks(e)
            result["envs"][env] = e
    return result


__all__ = [
    "BANDS",
    "TARGETS",
    "band_order",
    "band_places",
    "cached_band_truth",
    "env_checks",
    "gain_summary",
    "oracle_drives",
    "probe_bands",
    "reference_spearman",
    "route_costs",
    "route_lengths",
    "route_table",
    "run_benchmark",
    "sample_bands",
    "separability",
]
