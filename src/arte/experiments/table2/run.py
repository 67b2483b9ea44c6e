"""One Table II run (`run_table2`, the sweep engine's run function) and the study on the
engine (`Table2Study`, run by `arte.sweep.run_study`): the package docstring's steps 1-6."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from arte.core.costmap import write_costmaps
from arte.core.errors import InputError
from arte.costmap.build import mean_costmap, model_costmap
from arte.experiments.data.scoring import score
from arte.experiments.oracle import OracleCost
from arte.experiments.table2.records import (
    CostmapRecord,
    CostmapScore,
    ModelAccuracy,
    PmiInterval,
    Table2Run,
    Timing,
)
from arte.experiments.table2.report import write_table2
from arte.experiments.table2.routes import band_costs, route_band
from arte.experiments.table2.spec import ORACLES, RESULT_VERSION, Table2Spec, is_oracle
from arte.mapping.gridmap import GridMap
from arte.metrics.pmi import pmi_interval
from arte.metrics.stats import spearman
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.methods import method as method_of
from arte.pipeline.offline import class_probabilities
from arte.runners.episode import EpisodeObserver, NavigateConfig, navigate
from arte.runners.observer import each_cycle
from arte.runners.prior_map import PriorMap, keep_last_scan
from arte.runners.samples import (
    SampleSet,
    cache_path,
    cached_offline_model,
    collect_sets,
    map_path,
    replay_stream,
)
from arte.runners.tour import robot_geometry
from arte.runners.truth import (
    cached_oracle,
    cached_truth,
    read_places,
    truth_levels,
    world_grid_map,
)
from arte.supervision.cost import CostBins
from arte.sweep import Result, ResultStore, Standing


def model_accuracy(arte: Arte, data: SampleSet, bins: CostBins) -> ModelAccuracy:
    """The loop's C_r class accuracy, the MAE of its expected cost (`Arte.predict_cost`:
    class / (K - 1), or the Mean rule's cost) against the samples' class levels and its
    Spearman with the felt cost, on a sample set (classes under `bins`). Mean (no model): its
    cost read on the class scale."""
    patches = np.asarray(data.patches, np.float32)
    true_cls = bins.classify(data.costs)
    k = bins.k
    level = arte.predict_cost(patches).astype(np.float64)
    if arte.model is None:
        pred_cls = np.clip(np.rint(level * (k - 1)), 0, k - 1).astype(np.int64)
    else:
        pred_cls = class_probabilities(arte.model, patches).argmax(axis=1)
    return ModelAccuracy(
        accuracy=float(np.mean(pred_cls == true_cls)),
        mae=float(np.mean(np.abs(level - true_cls / (k - 1)))),
        spearman=spearman(level, data.costs),
        n=int(len(true_cls)),
    )


def seen_map_observer(arte: Arte, gmap: GridMap) -> EpisodeObserver:
    """A `navigate` observer that inserts every scan `arte` places into `gmap`, the map of
    everything seen, with the loop's own evidence: the scan's origin (rays) and the body's
    footprint at the loop's latest pose, so that it judges a tall cell as the loop's map does.
    A scan counts when the loop's scan count grew since the last cycle (from now on)."""
    scans = arte.scans

    def observe(_step: object, _res: object, loop: Arte) -> None:
        nonlocal scans
        if loop.scans > scans:
            keep_last_scan(gmap, loop)
        scans = loop.scans

    return each_cycle(observe)


def _first(data: SampleSet, n: int) -> SampleSet:
    """The first `n` samples of a set (those a run learned from)."""
    return dataclasses.replace(data, patches=data.patches[:n], costs=data.costs[:n], xy=data.xy[:n])


def run_table2(
    spec: Table2Spec, progress: Callable[[str, float, float], None] | None = None
) -> Result:
    """One run of the study (the package docstring's steps 1-6): its `Table2Run` as JSON, the
    engine's run function. `progress(stage, done, total)` hears of the online replay (samples)
    and the drive (simulated seconds)."""
    from arte.sim import make_world  # MuJoCo is optional: imported where a run needs it

    t_start = time.perf_counter()
    walls: dict[str, float] = {}

    def lap(stage: str) -> None:
        walls[stage] = round(time.perf_counter() - t_start - sum(walls.values()), 2)

    env, seed, method = spec.env, spec.trial, spec.method
    world = make_world(env, "online", seed)
    loop = method_of("mean" if is_oracle(method) else method)
    cfg = replace(ArteConfig(method=loop.name, seed=seed), robot=robot_geometry(world))
    configure_threads(cfg)
    off = cached_offline_model(
        env, seed, cfg, samples=spec.set_size, cache_dir=spec.cache_dir, first=spec.offline_samples
    )
    hold = spec.holdout_seed
    seeds = [seed, hold] if spec.heldout else [seed]
    sets = collect_sets([env], ["offline", "online"], seeds, spec.set_size, spec.cache_dir)
    online = sets[(env, "online", seed)]
    prior = None
    if spec.prior == "tour":  # the online tour's map, kept beside its samples
        collect_sets([env], ["online"], [seed], spec.set_size, spec.cache_dir, maps=True)
        prior = PriorMap.load(
            map_path(cache_path(spec.cache_dir, env, "online", seed, spec.set_size))
        )
    heldout_sets = (
        {"online_heldout": sets[(env, "online", hold)],
         "offline_heldout": sets[(env, "offline", hold)]}
        if spec.heldout else {}
    )  # fmt: skip
    eval_sets = {
        **heldout_sets,
        "online_learned": _first(online, spec.online_samples),
        "offline_learned": _first(sets[(env, "offline", seed)], spec.offline_samples),
    }
    arte = Arte(cfg, off if loop.needs_offline else None)
    oracle = None
    if is_oracle(method):  # the class truth of the online world, or of its offline condition
        class_truth = cached_oracle(env, seed, cfg, spec.cache_dir, condition=ORACLES[method])
        oracle = OracleCost(class_truth, off.bins, world)
    lap("setup")

    # 2. the online data, replayed as it arrives driving (the live loop's batching and replay)
    if loop.learns:
        replay_stream(
            arte, online.to_samples()[: spec.online_samples],
            progress=None if progress is None else lambda d, t: progress("online", d, t),
        )  # fmt: skip
    steps_before = arte.step_count

    def accuracies() -> dict[str, ModelAccuracy]:
        if oracle is not None:
            return {}
        return {k: model_accuracy(arte, s, off.bins) for k, s in eval_sets.items()}

    acc_before = accuracies()
    lap("online")

    # 3. start to goal, learning on
    gmap = world_grid_map(world)
    try:
        drive_progress = None if progress is None else lambda t, T: progress("drive", t, T)
        res = navigate(
            world, arte, NavigateConfig(max_time_s=spec.max_time_s), seed=seed,
            progress=drive_progress, observers=[seen_map_observer(arte, gmap)],
            local_costmap=None if oracle is None else oracle.costmap, prior=prior,
            prior_seen=gmap,
        )  # fmt: skip
    finally:
        arte.close()
    lap("navigate")

    # 4. the costmaps against the probe's truth
    lay, cn, lethal = gmap.cost_inputs()
    known = lay.known
    if arte.model is None:
        final = mean_costmap(cn, known, lethal, lay.spec, cfg.costmap)
        if oracle is not None:
            final = oracle.costmap(final)
    else:
        final = model_costmap(arte.model, cn, known, lethal, lay.spec, cfg.costmap)
    places, strata, truth = cached_truth(env, seed, spec.places, cfg, spec.cache_dir)
    level = truth_levels(truth, off.bins)
    odom_places = res.odom_to_world.inverse().transform_points(
        np.column_stack([places, np.zeros(len(places))])
    )[:, :2]
    measured = ~np.isnan(level)
    scores = {}
    for name, cm in (("final", final), ("planner", res.costmap)):
        pred, plethal = read_places(cm, odom_places)
        sc = score(
            method, env, pred[measured], plethal[measured], level[measured], n_boot=spec.n_boot
        )
        scores[name] = CostmapScore(sc, tuple(pred.tolist()), tuple(plethal.tolist()))
    costmap = CostmapRecord(
        tuple(truth.tolist()), tuple(level.tolist()), tuple(strata), int((~measured).sum()),
        scores["final"], scores["planner"],
    )  # fmt: skip
    lap("score")

    # 5. the model's accuracy on samples it never learned from (and on those it did)
    acc_after = accuracies()

    # 6. Fig. 5's data
    maps = None
    if spec.out_dir is not None:
        o2w = res.odom_to_world
        maps = f"maps/{spec.key()}.npz"
        write_costmaps(
            Path(spec.out_dir) / maps,
            {"final": final, "planner": res.costmap},
            true_xy=res.true_xy,
            odom_xy=res.odom_xy,
            odom_to_world=np.array([o2w.position[0], o2w.position[1], o2w.yaw_rad]),
            start_xy=np.array(res.start_xy),
            goal_xy=np.array(res.goal_xy),
        )
    lap("accuracy+maps")
    try:
        top5: tuple[float, ...] | None = tuple(pmi_interval(res.imu, seed=seed))
    except InputError:  # a drive too short to score
        top5 = None
    walls["total"] = round(time.perf_counter() - t_start, 2)
    return Table2Run(
        env=env,
        method=method,
        trial=seed,
        holdout_seed=hold if spec.heldout else None,
        success=res.success,
        reason=res.reason,
        message=res.message,
        time_s=res.time_s,
        path_length_m=res.path_length_m,
        goal_distance_m=res.goal_distance_m,
        route=route_band(res.true_xy),
        band_costs={
            "final": band_costs(final, res.odom_to_world),
            "planner": band_costs(res.costmap, res.odom_to_world),
        },
        pmi=res.pmi,
        pmi_interval=PmiInterval(top5),
        learning_steps_before_drive=steps_before,
        learning_steps=int(arte.step_count),
        samples_learned_driving=res.samples,
        replans=res.replans,
        no_path_cycles=res.no_path_cycles,
        costmap=costmap,
        accuracy={"before_drive": acc_before, "after_run": acc_after},
        maps=maps,
        wall_s=walls,
        timings_ms={
            k: Timing(v["p50"], v["p95"], int(v["n"]))
            for k, v in res.timings_ms.items()
            if "." not in k
        },
        host=platform.node(),
        torch=torch.__version__,
    ).to_json()


# --------------------------------------------------------------------------------------------
# the study


def store(out: str | os.PathLike[str]) -> ResultStore:
    """The study's result store: `<out>/runs/<key>.json`."""
    return ResultStore(Path(out) / "runs", version=RESULT_VERSION)


def prepare_cache(
    specs: Sequence[Table2Spec],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Collect the sample sets the runs will read and that the cache lacks (offline and online
    tours of every trial and held-out seed), in `workers` processes, before the runs start: so
    that parallel runs do not collect the same set at once; with the online tours' maps where
    a run starts from one (`Table2Spec.prior`)."""
    by_dir: dict[tuple[str, int], set[tuple[str, int]]] = {}
    mapped: dict[tuple[str, int], set[tuple[str, int]]] = {}
    for s in specs:
        if s.prior == "tour":
            mapped.setdefault((s.cache_dir, s.set_size), set()).add((s.env, s.trial))
        by_dir.setdefault((s.cache_dir, s.set_size), set()).update(
            {(s.env, s.trial), (s.env, s.holdout_seed)} if s.heldout else {(s.env, s.trial)}
        )
    for (cache, n), pairs in by_dir.items():
        for env in sorted({e for e, _ in pairs}):
            seeds = sorted({t for e, t in pairs if e == env})
            collect_sets([env], ["offline", "online"], seeds, n, cache, workers, progress)
    for (cache, n), pairs in mapped.items():
        for env in sorted({e for e, _ in pairs}):
            seeds = sorted({t for e, t in pairs if e == env})
            collect_sets([env], ["online"], seeds, n, cache, workers, progress, maps=True)


@dataclass(frozen=True, slots=True)
class Table2Study:
    """Table II on the sweep engine (a `sweep.Study`): runs stored in `out`/runs, the report
    (`write_table2`, over `specs`) in `out`, rewritten after every run.

    Attributes:
        out: the study's folder.
        specs: the requested runs (the report counts those without a result).
        command: the command line the report gives to resume the study.
    """

    out: Path
    specs: tuple[Table2Spec, ...]
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`."""
        return store(self.out)

    def prepare(self, specs: Sequence[Table2Spec]) -> None:
        """Nothing beyond the specs: a `Table2Spec` checks its env and method when built, and a
        run collects the sample sets it lacks (`prepare_cache` collects them first, in
        parallel)."""

    def run_fn(self) -> Callable[[Table2Spec], Result]:
        """`run_into` this study's folder."""
        return functools.partial(run_into, str(self.out))

    def label(self, spec: Table2Spec, record: Result) -> str:
        """`<key>: <ending>, PMI-Top5% z <value>`: a run's line in the progress."""
        top5 = Table2Run.from_json(record).pmi.get("top5", {}).get("z", math.nan)
        return f"{spec.key()}: {record.get('reason')}, PMI-Top5% z {top5:.3f}"

    def write_report(self, standing: Standing) -> None:
        """`write_table2` of what is stored, and of the runs that failed."""
        write_table2(
            standing.results, self.out, self.specs, failures=standing.failures,
            command=self.command,
        )  # fmt: skip


def run_into(out: str, spec: Table2Spec) -> Result:
    """`run_table2` of `spec`, its maps written under `out` unless the spec names a folder."""
    return run_table2(spec if spec.out_dir is not None else replace(spec, out_dir=out))


__all__ = [
    "Table2Study",
    "model_accuracy",
    "prepare_cache",
    "run_into",
    "run_table2",
    "seen_map_observer",
    "store",
]
