"""`arte experiment table2`: the paper's Table II (and Fig. 5) in the simulator, on the sweep
engine.

One run is one (env, method, trial); the trial is the seed of everything in the run: the
worlds, the sensors' noise, the Off model's initialisation, the learner's draws, RRTx and MPPI.
All methods of a trial share it, so their runs differ by the method alone (paired by trial in
the report). The protocol follows §V-A:

1. **Off**: the Off model is trained on the first `offline_samples` (500) samples of the cached
   offline tour of (env, trial) (`learnability.cached_offline_model`, collected once if
   missing). Its C_r classes (bins) are the trial's classes for every method, Mean included
   (for the truth and the accuracy).
2. **Online data** (FT, ER, MIR, ERU = ARTE): the learner starts from the Off model and first
   learns from the first `online_samples` (500) samples of the cached online tour of the same
   world (the scripted roaming tour of (env, "online", trial), as `arte evaluate` learns from
   its online drive). The cached set keeps no cycle boundaries, so each sample is replayed as
   one cycle's arrival: `add_samples([s])` then `process()`, the live loop's queue and batching
   (a step whenever `min_online_batch` samples wait, of at most `max_online_batch`: 50 steps
   of 10 at the defaults). Mean and Off learn nothing; Off stays frozen.
3. **Navigation**: `navigate` from the start to the goal of the `online` world (RRTx on the
   fused global costmap, MPPI along the path, `max_time_s` of simulated time), the learners
   learning on from the samples the drive makes. PMI (max, top1, top5 × z, roll, pitch, yaw),
   success, time and path length come from it. Every scan ARTE placed is also inserted into a
   map of the whole world (`evaluate.world_grid_map`), for step 4.
4. **Costmap against the truth** (`evaluate`'s scoring): `places` (60) places of the world chosen
   from the trial alone before any model ran (`evaluate.choose_places`), their felt cost probed
   in a copy of the online world (`evaluate.probe_truth`, cached per world under the cache
   folder) on the class scale of the trial's bins; scored are the final model's footprint
   costmap over everything the run saw (`final`) and the planner's fused global costmap at the
   end (`planner`): Spearman and MAE with bootstrap 95 % intervals (`scoring.score`). Mean's
   cost is the C_n average, not a class: its MAE is not on that scale.
5. **Model accuracy after the run** on samples it never learned from: the online and offline
   tours of the world of seed `trial + 1` (`holdout_seed`), of the same env: adaptation (the
   online condition) and forgetting (the offline condition). Accuracy is the C_r class of the
   model's most probable class (Mean: its cost read on the class scale) against the sample's
   class under the trial's bins; MAE is the expected cost's (class / (K - 1)) against the
   sample's class level; Spearman its rank correlation with the felt cost. The same is kept for
   the sets learned from, and after step 2 (before the drive).
6. **Artifacts**: `<out>/maps/<key>.npz`: both costmaps of step 4 (cost, uncertainty, lethal,
   unknown, grid), the driven trajectory (truth, world frame; odometry), the odom -> world
   transform at the end, the start and the goal: Fig. 5's data.

`run_table2(spec)` is the engine's run function; `run_study` runs the specs on the engine
(`sweep.run_sweep`: resumable, Ray tasks for `workers > 1` or a `ray_address`) and rewrites the
report after every run; `write_table2(results, out)` is the report: `table2.md`, `table2.json`
and `fig5_<env>.png`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import platform
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.costmap import costmap_arrays, load_costmap
from arte.core.errors import ConfigError, InputError
from arte.core.io import atomic_write, atomic_write_text
from arte.core.limits import (
    MAX_DURATION_S,
    MAX_SEED,
    check_int,
    check_number,
    check_study_sizes,
)
from arte.experiments.paired import paired_table, pooled_lines
from arte.experiments.sweep import Result, ResultStore, SweepError, run_sweep
from arte.metrics.pmi import COMPONENTS
from arte.pipeline.config import LEARNING_METHODS, METHODS

RESULT_VERSION = 3
ENVS = ("env1", "env2", "env3")
SET_SIZE = 500
"""Samples of every cached tour (offline and online) the runs read their data from."""
PMI_METRICS = ("max", "top1", "top5")
PMI_LABELS = {"max": "PMI-Max", "top1": "PMI-abs-Top1%", "top5": "PMI-abs-Top5%"}
LABELS = {
    "mean": "Mean", "off": "Off", "ft": "FT", "er": "ER", "mir": "MIR", "eru": "ARTE",
    "oracle": "Oracle",
}  # fmt: skip
ORACLE = "oracle"
"""The bound: the same planner and tracker on the simulator's true felt cost
(`arte.experiments.oracle`); not a method of `Arte`."""
STUDY_METHODS = (*METHODS, ORACLE)
NEW = "eru"
"""The method the paired differences put first (ARTE = ERU)."""


def label(method: str) -> str:
    """The method's name in the report (ERU is the paper's ARTE)."""
    return LABELS.get(method, method)


@dataclass(frozen=True, slots=True)
class Table2Spec:
    """One Table II run (the module docstring says what it does).

    Attributes:
        env: env1, env2 or env3.
        method: mean, off, ft, er, mir, eru, or oracle (the true felt cost's costmap).
        trial: the seed of the run (worlds, sensors, models, planner, tracker).
        offline_samples: the Off model's samples (first of the cached offline tour, <= set_size).
        online_samples: samples learned before the drive (first of the cached online tour).
        set_size: samples of each cached tour (500, the paper's; a short test uses fewer, so
            that a fresh machine collects its tours in seconds).
        max_time_s: simulated seconds before the drive ends as a timeout.
        places: places scored against the probe (a multiple of 10).
        n_boot: bootstrap resamples of the intervals.
        heldout: score adaptation and forgetting on the held-out seed's tours (`holdout_seed`);
            False (the demo) skips them and their collection.
        cache_dir: the sample and truth cache (not part of the identity).
        out_dir: where `maps/<key>.npz` is written (not part of the identity; None: nowhere).
    """

    env: str
    method: str
    trial: int
    offline_samples: int = SET_SIZE
    online_samples: int = SET_SIZE
    set_size: int = SET_SIZE
    max_time_s: float = 180.0
    places: int = 60
    n_boot: int = 2000
    heldout: bool = True
    cache_dir: str = "runs/cache"
    out_dir: str | None = None

    def __post_init__(self) -> None:
        from arte.sim.envs import get_env

        get_env(self.env)
        if self.method not in STUDY_METHODS:
            raise ConfigError(
                f"unknown method {self.method!r}; choose from {', '.join(STUDY_METHODS)}"
            )
        if self.trial < 0:
            raise ConfigError(f"trial must be >= 0, got {self.trial}")
        n = self.set_size
        if not 10 <= self.offline_samples <= n or not 10 <= self.online_samples <= n:
            raise ConfigError(
                f"offline_samples and online_samples must lie in [10, set_size {n}], got "
                f"{self.offline_samples}, {self.online_samples}"
            )
        if self.places < 10 or self.places % 10:
            raise ConfigError(f"places must be a multiple of 10, got {self.places}")
        if not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ConfigError(f"max_time_s must be > 0, got {self.max_time_s}")
        if self.n_boot < 1:
            raise ConfigError(f"n_boot must be >= 1, got {self.n_boot}")
        check_study_sizes("Table2Spec", self)
        check_int("Table2Spec", "trial", self.trial, 0, MAX_SEED - 1)  # the held-out seed: +1
        check_number("Table2Spec", "max_time_s", self.max_time_s, lo=0, lo_open=True,
                     hi=MAX_DURATION_S, unit="s")  # fmt: skip

    @property
    def holdout_seed(self) -> int:
        """The seed of the held-out world whose samples score adaptation and forgetting."""
        return self.trial + 1

    def identity(self) -> dict[str, Any]:
        """The fields that decide the result (the cache and output folders do not)."""
        d = dataclasses.asdict(self)
        d.pop("cache_dir")
        d.pop("out_dir")
        return d

    def key(self) -> str:
        """`<env>-<method>-t<trial>`, and the settings that differ from the defaults."""
        parts = [self.env, self.method, f"t{self.trial}"]
        if self.offline_samples != SET_SIZE:
            parts.append(f"off{self.offline_samples}")
        if self.online_samples != SET_SIZE:
            parts.append(f"on{self.online_samples}")
        if self.set_size != SET_SIZE:
            parts.append(f"n{self.set_size}")
        if self.max_time_s != 180.0:
            parts.append(f"T{self.max_time_s:g}")
        if self.places != 60:
            parts.append(f"p{self.places}")
        if self.n_boot != 2000:
            parts.append(f"b{self.n_boot}")
        if not self.heldout:
            parts.append("noheld")
        return "-".join(parts)


def study_specs(
    trials: int | Sequence[int],
    envs: Sequence[str] = ENVS,
    methods: Sequence[str] = METHODS,
    **fields: Any,
) -> list[Table2Spec]:
    """Every run of a study, trial-major (every cell of the table gets trial 0 before any gets
    trial 1), then env, then method."""
    trial_list = list(range(trials)) if isinstance(trials, int) else list(trials)
    return [Table2Spec(e, m, t, **fields) for t in trial_list for e in envs for m in methods]


# --------------------------------------------------------------------------------------------
# the run


def _clean(obj: Any) -> Any:
    """JSON-safe: NaN -> None, ±inf -> "inf"/"-inf", numpy scalars and arrays to Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return obj


def _floats(values: Sequence[Any]) -> np.ndarray:
    """`_clean`'s numbers back: None -> NaN, "inf" -> inf."""
    return np.array(
        [
            math.nan if v is None else (math.inf if v == "inf" else -math.inf if v == "-inf" else v)
            for v in values
        ],
        dtype=np.float64,
    )


def cached_truth(
    env: str,
    seed: int,
    places: int,
    config: Any,
    cache_dir: str | Path,
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(places (N, 2) world, strata, felt cost (N,)) of the online world of `env` / `seed`:
    places from `evaluate.choose_places`, truth from `evaluate.probe_truth` in a world built
    for it; cached as `truth-<set key>.npz` beside the sample sets (the key holds the
    environment's parameters and the supervision settings)."""
    from arte.experiments.drive import ROAM_GOAL_RADIUS_M
    from arte.experiments.evaluate import choose_places, probe_truth
    from arte.experiments.learnability import cache_key
    from arte.sim import make_world

    path = Path(cache_dir) / f"truth-{cache_key(env, 'online', seed, places)}.npz"
    if path.is_file():
        with np.load(path) as z:
            return z["places"], [str(s) for s in z["strata"]], z["truth"]
    world = make_world(env, "online", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    xy, strata = choose_places(world.routes, places, seed)
    truth = probe_truth(world, xy, config)

    def write(f: Any) -> None:
        np.savez_compressed(f, places=xy, strata=np.array(strata), truth=truth)

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, write)
    return xy, strata, truth


class _SeenMap:
    """`navigate`'s ARTE with every placed scan also inserted into a map of the whole world
    (the map of everything seen); everything else is the wrapped `Arte`'s."""

    def __init__(self, arte: Any, gmap: Any) -> None:
        self._arte = arte
        self._gmap = gmap

    def process(self, *args: Any, **kwargs: Any) -> Any:
        scans = self._arte.scans
        res = self._arte.process(*args, **kwargs)
        if self._arte.scans > scans and self._arte.last_scan_map is not None:
            # the loop's own evidence: the scan's origin (rays) and the body's footprint, so the
            # map of everything seen judges a tall cell as the loop's map does
            pose = self._arte._pose
            if pose is not None:
                self._gmap.mark_traversed(pose, self._arte.robot)
            self._gmap.insert(self._arte.last_scan_map, origin=self._arte.last_scan_origin)
        return res

    def __getattr__(self, name: str) -> Any:
        return getattr(self._arte, name)


ROUTE_BANDS = (
    ("north", 7.0, math.inf),
    ("north of the road", 3.0, 7.0),
    ("road", -3.0, 3.0),
    ("south of the road", -7.0, -3.0),
    ("south", -math.inf, -7.0),
)
"""A drive's route is where its middle stretch (|x| <= 10 m, world) keeps to, by the median y:
the road's band (|y| <= 3 m, envs.py's centre band), the detour bands (|y| >= 7 m, around
y = ±10 m), or the ground between them, beside the road."""


def band_of(median_y_m: float) -> str:
    """The `ROUTE_BANDS` name of a median y."""
    for name, lo, hi in ROUTE_BANDS:
        if lo <= median_y_m <= hi:
            return name
    return "none"


BAND_RECTS = {
    "north": (-13.0, 8.5, 13.0, 11.5),
    "direct": (-13.0, -1.5, 13.0, 1.5),
    "south": (-13.0, -11.5, 13.0, -8.5),
}
"""World (x0, y0, x1, y1) of each route's straight middle stretch, 3 m wide (envs.py)."""


def band_costs(cm: Any, odom_to_world: Any) -> dict[str, float | None]:
    """Mean cost of costmap `cm` (odometry frame) over the known, non-lethal cells of each
    band of `BAND_RECTS` (None where it knows none): where the routes differ, what each
    costmap says they cost."""
    gx, gy = cm.spec.cell_centers()
    w = odom_to_world.transform_points(np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)]))
    ok = (~cm.unknown & ~cm.lethal).ravel()
    cost = cm.cost.ravel()
    out: dict[str, float | None] = {}
    for band, (x0, y0, x1, y1) in BAND_RECTS.items():
        m = ok & (w[:, 0] >= x0) & (w[:, 0] <= x1) & (w[:, 1] >= y0) & (w[:, 1] <= y1)
        out[band] = round(float(cost[m].mean()), 4) if m.any() else None
    return out


def route_band(true_xy: Any) -> dict[str, Any]:
    """{"band": a `ROUTE_BANDS` name or none, "median_y_m": ...} of a (N, 2) world trajectory
    (none: it never reached the middle stretch)."""
    xy = np.asarray(true_xy, np.float64).reshape(-1, 2)
    mid = xy[np.abs(xy[:, 0]) <= 10.0] if xy.size else xy
    if not mid.size:
        return {"band": "none", "median_y_m": None}
    y = float(np.median(mid[:, 1]))
    return {"band": band_of(y), "median_y_m": round(y, 3)}


def model_accuracy(arte: Any, data: Any, bins: Any) -> dict[str, Any]:
    """The model's C_r class accuracy, the MAE of its expected cost (class / (K - 1)) against
    the samples' class levels and its Spearman with the felt cost, on a `SampleSet` (classes
    under `bins`). Mean (no model): its cost read on the class scale."""
    import torch

    from arte.experiments.scoring import spearman

    patches = np.asarray(data.patches, np.float32)
    true_cls = bins.classify(data.costs)
    k = bins.k
    if arte.model is None:
        level = patches.mean(axis=(1, 2, 3)).astype(np.float64)
        pred_cls = np.clip(np.rint(level * (k - 1)), 0, k - 1).astype(np.int64)
    else:
        model = arte.model
        was = model.training
        model.eval()
        try:
            with torch.no_grad():
                probs = torch.softmax(model(torch.from_numpy(patches)), dim=1).numpy()
        finally:
            model.train(was)
        level = bins.expected_cost(probs).astype(np.float64)
        pred_cls = probs.argmax(axis=1)
    return {
        "accuracy": float(np.mean(pred_cls == true_cls)),
        "mae": float(np.mean(np.abs(level - true_cls / (k - 1)))),
        "spearman": spearman(level, data.costs),
        "n": int(len(true_cls)),
    }


def run_table2(
    spec: Table2Spec, progress: Callable[[str, float, float], None] | None = None
) -> Result:
    """One run of the study (the module docstring's steps 1-6); the engine's run function.
    `progress(stage, done, total)` hears of the online replay (samples) and the drive
    (simulated seconds)."""
    import torch

    from arte.costmap.build import mean_costmap, model_costmap
    from arte.experiments.drive import robot_geometry
    from arte.experiments.evaluate import read_places, truth_levels, world_grid_map
    from arte.experiments.learnability import cached_offline_model, collect_sets
    from arte.experiments.navigate import NavigateConfig, navigate
    from arte.experiments.scoring import score
    from arte.pipeline.arte import Arte, configure_threads
    from arte.pipeline.config import ArteConfig
    from arte.sim import make_world

    t_start = time.perf_counter()
    walls: dict[str, float] = {}

    def lap(stage: str) -> None:
        walls[stage] = round(time.perf_counter() - t_start - sum(walls.values()), 2)

    env, seed, method = spec.env, spec.trial, spec.method
    world = make_world(env, "online", seed)
    loop_method = "mean" if method == ORACLE else method
    cfg = replace(ArteConfig(method=loop_method, seed=seed), robot=robot_geometry(world))
    configure_threads(cfg)
    off = cached_offline_model(
        env, seed, cfg, samples=spec.set_size, cache_dir=spec.cache_dir, first=spec.offline_samples
    )
    hold = spec.holdout_seed
    seeds = [seed, hold] if spec.heldout else [seed]
    sets = collect_sets([env], ["offline", "online"], seeds, spec.set_size, spec.cache_dir)
    online = sets[(env, "online", seed)]
    heldout_sets = (
        {"online_heldout": sets[(env, "online", hold)],
         "offline_heldout": sets[(env, "offline", hold)]}
        if spec.heldout else {}
    )  # fmt: skip
    eval_sets = {
        **heldout_sets,
        "online_learned": dataclasses.replace(
            online,
            patches=online.patches[: spec.online_samples],
            costs=online.costs[: spec.online_samples],
            xy=online.xy[: spec.online_samples],
        ),
        "offline_learned": dataclasses.replace(
            sets[(env, "offline", seed)],
            patches=sets[(env, "offline", seed)].patches[: spec.offline_samples],
            costs=sets[(env, "offline", seed)].costs[: spec.offline_samples],
            xy=sets[(env, "offline", seed)].xy[: spec.offline_samples],
        ),
    }
    arte = Arte(cfg, off if loop_method != "mean" else None)
    oracle = None
    if method == ORACLE:
        from arte.experiments.oracle import OracleArte, cached_oracle

        truth_classes = cached_oracle(env, seed, cfg, spec.cache_dir)
        oracle = OracleArte(arte, truth_classes, off.bins, world)
    lap("setup")

    # 2. the online data, replayed one sample per cycle (the live loop's batching)
    if method in LEARNING_METHODS:
        replay = online.to_samples()[: spec.online_samples]
        for i, sample in enumerate(replay):
            arte.add_samples([sample])
            arte.process()
            if progress is not None and (i + 1) % 10 == 0:
                progress("online", i + 1, len(replay))
    steps_before = arte.step_count
    acc_before = (
        {k: model_accuracy(arte, s, off.bins) for k, s in eval_sets.items()}
        if oracle is None else {}
    )  # fmt: skip
    lap("online")

    # 3. start to goal, learning on
    gmap = world_grid_map(world)
    try:
        drive_progress = None if progress is None else lambda t, T: progress("drive", t, T)
        res = navigate(
            world, _SeenMap(oracle or arte, gmap), NavigateConfig(max_time_s=spec.max_time_s),
            seed=seed,
            progress=drive_progress,
        )  # fmt: skip
    finally:
        arte.close()
    lap("navigate")

    # 4. the costmaps against the probe's truth
    lay = gmap.layers()
    cn, known, lethal = gmap.nature_cost(lay), lay.known, gmap.constraint_mask(lay)
    if arte.model is None:
        final = mean_costmap(cn, known, lethal, lay.spec, cfg.costmap)
        if oracle is not None:
            final = oracle.oracle_costmap(final)
    else:
        final = model_costmap(arte.model, cn, known, lethal, lay.spec, cfg.costmap)
    places, strata, truth = cached_truth(env, seed, spec.places, cfg, spec.cache_dir)
    level = truth_levels(truth, off.bins)
    odom_places = res.odom_to_world.inverse().transform_points(
        np.column_stack([places, np.zeros(len(places))])
    )[:, :2]
    measured = ~np.isnan(level)
    costmap: dict[str, Any] = {
        "truth_raw": truth,
        "truth_level": level,
        "strata": strata,
        "unmeasured": int((~measured).sum()),
    }
    for name, cm in (("final", final), ("planner", res.costmap)):
        pred, plethal = read_places(cm, odom_places)
        sc = score(
            method, env, pred[measured], plethal[measured], level[measured], n_boot=spec.n_boot
        )
        costmap[name] = {**sc.to_json(), "pred": pred, "pred_lethal": plethal}
    lap("score")

    # 5. the model's accuracy on samples it never learned from (and on those it did)
    acc_after = (
        {k: model_accuracy(arte, s, off.bins) for k, s in eval_sets.items()}
        if oracle is None else {}
    )  # fmt: skip

    # 6. Fig. 5's data
    maps = None
    if spec.out_dir is not None:
        o2w = res.odom_to_world
        arrays = {
            **costmap_arrays("final", final),
            **costmap_arrays("planner", res.costmap),
            "true_xy": res.true_xy,
            "odom_xy": res.odom_xy,
            "odom_to_world": np.array([o2w.position[0], o2w.position[1], o2w.yaw_rad]),
            "start_xy": np.array(res.start_xy),
            "goal_xy": np.array(res.goal_xy),
        }
        maps = f"maps/{spec.key()}.npz"
        path = Path(spec.out_dir) / maps
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]
    lap("accuracy+maps")
    from arte.metrics.pmi import pmi_interval

    try:
        top5 = list(pmi_interval(res.imu, seed=seed))
    except InputError:  # a drive too short to score
        top5 = None
    walls["total"] = round(time.perf_counter() - t_start, 2)
    return _clean({
        "env": env,
        "method": method,
        "trial": seed,
        "holdout_seed": hold if spec.heldout else None,
        "success": res.success,
        "reason": res.reason,
        "message": res.message,
        "time_s": res.time_s,
        "path_length_m": res.path_length_m,
        "goal_distance_m": res.goal_distance_m,
        "route": route_band(res.true_xy),
        "band_costs": {
            "final": band_costs(final, res.odom_to_world),
            "planner": band_costs(res.costmap, res.odom_to_world),
        },
        "pmi": res.pmi,
        "pmi_interval": {"top5_z": top5},
        "learning_steps_before_drive": steps_before,
        "learning_steps": int(arte.step_count),
        "samples_learned_driving": res.samples,
        "replans": res.replans,
        "no_path_cycles": res.no_path_cycles,
        "costmap": costmap,
        "accuracy": {"before_drive": acc_before, "after_run": acc_after},
        "maps": maps,
        "wall_s": walls,
        "timings_ms": {k: v for k, v in res.timings_ms.items() if "." not in k},
        "host": platform.node(),
        "torch": torch.__version__,
    })  # fmt: skip


# --------------------------------------------------------------------------------------------
# the report


def _spec_of(record: Mapping[str, Any]) -> Table2Spec:
    fields = {f.name for f in dataclasses.fields(Table2Spec)}
    return Table2Spec(**{k: v for k, v in record["spec"].items() if k in fields})


def _num(v: Any) -> float:
    if v is None:
        return math.nan
    if v == "inf":
        return math.inf
    if v == "-inf":
        return -math.inf
    return float(v)


def _get(record: Mapping[str, Any], path: Sequence[str]) -> float:
    """The number at `path` in a run record (NaN where absent)."""
    v: Any = record
    for p in path:
        if not isinstance(v, Mapping) or p not in v:
            return math.nan
        v = v[p]
    if isinstance(v, bool):
        return float(v)
    return _num(v)


@dataclass(frozen=True, slots=True)
class Metric:
    """One per-run number of the report: its row label, where it is in a run record, whether
    lower is better, and (`success_only`) whether only runs that reached the goal count."""

    name: str
    path: tuple[str, ...]
    lower_is_better: bool = True
    success_only: bool = False
    fmt: str = ".3f"
    rate: bool = False
    """A 0/1 number: the table shows 'successes/runs', the paired differences the rate's."""


PMI_ROWS = tuple(
    Metric(f"{PMI_LABELS[m]} {c}", ("pmi", m, c)) for m in PMI_METRICS for c in COMPONENTS
)
NAV_ROWS = (
    Metric("success (runs that reached the goal)", ("success",), False, fmt=".2f", rate=True),
    Metric("time s (successful runs)", ("time_s",), success_only=True, fmt=".1f"),
    Metric("path length m (successful runs)", ("path_length_m",), success_only=True, fmt=".1f"),
)
COSTMAP_ROWS = (
    Metric("costmap Spearman (final model)", ("costmap", "final", "spearman", "estimate"),
           lower_is_better=False, fmt=".2f"),
    Metric("costmap MAE (final model)", ("costmap", "final", "mae", "estimate"), fmt=".3f"),
)  # fmt: skip
ACCURACY_ROWS = (
    Metric("adaptation: online held-out accuracy",
           ("accuracy", "after_run", "online_heldout", "accuracy"), lower_is_better=False),
    Metric("adaptation: online held-out MAE",
           ("accuracy", "after_run", "online_heldout", "mae")),
    Metric("forgetting: offline held-out accuracy",
           ("accuracy", "after_run", "offline_heldout", "accuracy"), lower_is_better=False),
    Metric("forgetting: offline held-out MAE",
           ("accuracy", "after_run", "offline_heldout", "mae")),
)  # fmt: skip
PAIRED_ROWS = (*PMI_ROWS, *NAV_ROWS, *COSTMAP_ROWS, *ACCURACY_ROWS)
HEADLINE = ("PMI-Max z", "PMI-abs-Top5% z")
"""Metrics whose pooled paired differences are also given as bullets (pairs won)."""


def _value(record: Mapping[str, Any], metric: Metric) -> float:
    if metric.success_only and not record.get("success"):
        return math.nan
    return _get(record, metric.path)


def _finite(values: Sequence[float]) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    return arr[np.isfinite(arr)]


def _mean_std(values: Sequence[float], fmt: str, expected: int) -> str:
    """'mean (std)' over the finite values (sample std); ' n=k' when k < `expected`."""
    arr = _finite(values)
    if arr.size == 0:
        return "—"
    std = f"{arr.std(ddof=1):{fmt}}" if arr.size > 1 else "–"
    tail = f" n={arr.size}" if arr.size < expected else ""
    return f"{arr.mean():{fmt}} ({std}){tail}"


def _summary(values: Sequence[float]) -> dict[str, Any]:
    arr = _finite(values)
    return _clean({
        "mean": float(arr.mean()) if arr.size else math.nan,
        "std": float(arr.std(ddof=1)) if arr.size > 1 else math.nan,
        "n": int(arr.size),
    })  # fmt: skip


class _Study:
    """The requested runs, their stored results and what is missing, indexed for the report."""

    def __init__(
        self,
        results: Mapping[str, Mapping[str, Any]],
        specs: Sequence[Table2Spec] | None,
        failures: Mapping[str, str] | None,
    ) -> None:
        self.specs = list(specs) if specs is not None else [_spec_of(r) for r in results.values()]
        self.results = {s.key(): results[s.key()] for s in self.specs if s.key() in results}
        self.failures = dict(failures or {})
        self.envs = list(dict.fromkeys(s.env for s in self.specs))
        order = {m: k for k, m in enumerate(STUDY_METHODS)}
        self.methods = sorted(dict.fromkeys(s.method for s in self.specs), key=order.__getitem__)
        self.trials = sorted({s.trial for s in self.specs})
        self.by_cell: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
        self.expected: Counter[tuple[str, str]] = Counter()
        for s in self.specs:
            self.expected[(s.env, s.method)] += 1
            if s.key() in self.results:
                self.by_cell.setdefault((s.env, s.method), []).append(self.results[s.key()])
        self.missing = [s.key() for s in self.specs if s.key() not in self.results]

    def values(self, env: str, method: str, metric: Metric) -> list[float]:
        return [_value(r, metric) for r in self.by_cell.get((env, method), [])]

    def paired_values(self, metric: Metric, pooled: bool) -> dict[tuple[Any, Any, str], float]:
        """(cell, pair, method) -> value: cell = env (pair = trial), or 'all' (pair = env/trial)."""
        out: dict[tuple[Any, Any, str], float] = {}
        for s in self.specs:
            r = self.results.get(s.key())
            if r is None:
                continue
            cell, pair = ("all", f"{s.env}/{s.trial}") if pooled else (s.env, s.trial)
            out[(cell, pair, s.method)] = _value(r, metric)
        return out


def _bold_best(cells: list[str], means: list[float], lower: bool) -> list[str]:
    fin = [m for m in means if math.isfinite(m)]
    if len(fin) < 2:
        return cells
    best = min(fin) if lower else max(fin)
    return [
        f"**{c}**" if math.isfinite(m) and m == best else c
        for c, m in zip(cells, means, strict=True)
    ]


def _metric_table(study: _Study, env: str, rows: Sequence[Metric]) -> list[str]:
    methods = study.methods
    lines = [
        "| Metric | " + " | ".join(label(m) for m in methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for metric in rows:
        cells, means = [], []
        for m in methods:
            vals = study.values(env, m, metric)
            expected = study.expected[(env, m)]
            arr = _finite(vals)
            if metric.rate:
                cells.append(f"{int(arr.sum())}/{arr.size}" if arr.size else "—")
            else:
                cells.append(_mean_std(vals, metric.fmt, expected))
            means.append(float(arr.mean()) if arr.size else math.nan)
        cells = _bold_best(cells, means, metric.lower_is_better)
        lines.append(f"| {metric.name} | " + " | ".join(cells) + " |")
    return lines


def _pooled_costmap(study: _Study, env: str, method: str, which: str, n_boot: int) -> Any:
    """`scoring.score` over every finished trial of (env, method), stratified by trial."""
    from arte.experiments.scoring import score

    preds, lethals, truths, groups = [], [], [], []
    for r in study.by_cell.get((env, method), []):
        c = r.get("costmap", {})
        level = _floats(c.get("truth_level", []))
        measured = ~np.isnan(level)
        side = c.get(which, {})
        pred = _floats(side.get("pred", []))
        plethal = np.asarray(side.get("pred_lethal", []), bool)
        if pred.shape != level.shape or plethal.shape != level.shape:
            continue
        preds.append(pred[measured])
        lethals.append(plethal[measured])
        truths.append(level[measured])
        groups += [str(r.get("trial"))] * int(measured.sum())
    if not preds:
        return None
    return score(
        method, env, np.concatenate(preds), np.concatenate(lethals), np.concatenate(truths),
        groups=np.asarray(groups), n_boot=n_boot,
    )  # fmt: skip


def _iv(iv: Any) -> str:
    from arte.experiments.scoring import format_interval

    return format_interval(iv)


def _costmap_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    n_boot = min((s.n_boot for s in study.specs), default=2000)
    lines = [
        "| env | method | final model: Spearman [95 % CI] | final model: MAE [95 % CI] | "
        "per-trial Spearman mean (std) | planner's costmap: Spearman [95 % CI] | "
        "planner's costmap: MAE [95 % CI] | places n (lethal truth/pred, unknown) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    doc: dict[str, Any] = {}
    per_trial = Metric("s", ("costmap", "final", "spearman", "estimate"), fmt=".2f")
    for env in study.envs:
        for m in study.methods:
            final = _pooled_costmap(study, env, m, "final", n_boot)
            planner = _pooled_costmap(study, env, m, "planner", n_boot)
            if final is None or planner is None:
                lines.append(f"| {env} | {label(m)} | — | — | — | — | — | — |")
                continue
            doc[f"{env}/{m}"] = {"final": final.to_json(), "planner": planner.to_json()}
            trial_cell = _mean_std(study.values(env, m, per_trial), ".2f", study.expected[(env, m)])
            lines.append(
                f"| {env} | {label(m)} | {_iv(final.spearman)} | {_iv(final.mae)} | {trial_cell} | "
                f"{_iv(planner.spearman)} | {_iv(planner.mae)} | "
                f"{final.n} ({final.n_lethal_truth}/{final.n_lethal_pred}, {final.n_unknown}) |"
            )
    return lines, doc


def _band(record: Mapping[str, Any]) -> str:
    r = record.get("route")
    if not isinstance(r, Mapping):
        return "none"
    y = r.get("median_y_m")
    return band_of(float(y)) if isinstance(y, (int, float)) else str(r.get("band", "none"))


def _route_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    """Which band each method drove (per env), in how many trials ARTE's band differs from
    Off's, and how much of the Oracle's PMI-abs-Top5% gain over Off and Mean ARTE achieves."""
    if not study.results:
        return [], {}
    lines = [
        "## Routes and the Oracle",
        "",
        "Route: where a drive keeps to over |x| <= 10 m, by its median y: the road (|y| <= 3 "
        "m), beside it (3-7 m), or a detour band (north, south; |y| >= 7 m). "
        "Oracle: the same planner and tracker on the simulator's true felt cost per terrain "
        "class (`arte.experiments.oracle`): the bound of a learned costmap. ARTE's share of the "
        "Oracle's gain: (baseline − ARTE) / (baseline − Oracle) of the mean PMI-abs-Top5% z "
        "over the trials all three finished (1: as good as the Oracle, 0: no better than the "
        "baseline; undefined where the Oracle gains nothing).",
        "",
        "| env | " + " | ".join(label(m) for m in study.methods) + " |",
        "|---|" + "---|" * len(study.methods),
    ]
    doc: dict[str, Any] = {}
    top5 = Metric("top5", ("pmi", "top5", "z"))
    for env in study.envs:
        cells = []
        for m in study.methods:
            c = Counter(_band(r) for r in study.by_cell.get((env, m), []))
            cells.append(", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "—")
            doc.setdefault(env, {}).setdefault("bands", {})[label(m)] = dict(c)
        lines.append(f"| {env} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "What each costmap says the routes cost: the mean cost of the planner's final map over "
        "the road's middle stretch (|x| <= 13 m, |y| <= 1.5 m) minus that over the two detour "
        "bands (y = ±10 m), mean (std) over trials; > 0: the road looks costlier, a reason to "
        "detour.",
        "",
        "| env | " + " | ".join(label(m) for m in study.methods) + " |",
        "|---|" + "---|" * len(study.methods),
    ]
    for env in study.envs:
        cells = []
        for m in study.methods:
            gaps = []
            for r in study.by_cell.get((env, m), []):
                bc = r.get("band_costs", {}).get("planner", {})
                road, det = bc.get("direct"), [bc.get(b) for b in ("north", "south")]
                det = [d for d in det if d is not None]
                if road is not None and det:
                    gaps.append(float(road) - float(np.mean(det)))
            cells.append(_mean_std(gaps, "+.3f", len(study.by_cell.get((env, m), []))))
            doc.setdefault(env, {}).setdefault("road_minus_detour", {})[label(m)] = gaps
        lines.append(f"| {env} | " + " | ".join(cells) + " |")
    lines.append("")
    for env in study.envs:
        by_trial: dict[str, dict[int, Mapping[str, Any]]] = {}
        for s in study.specs:
            rec = study.results.get(s.key())
            if rec is not None and s.env == env:
                by_trial.setdefault(s.method, {})[s.trial] = rec
        bits = []
        if NEW in by_trial and "off" in by_trial:
            both = sorted(set(by_trial[NEW]) & set(by_trial["off"]))
            differ = sum(_band(by_trial[NEW][t]) != _band(by_trial["off"][t]) for t in both)
            bits.append(f"ARTE's route differs from Off's in {differ} of {len(both)} trials")
            doc[env]["arte_off_routes_differ"] = [differ, len(both)]
        for base in ("off", "mean"):
            if not all(m in by_trial for m in (NEW, base, ORACLE)):
                continue
            ts = sorted(set(by_trial[NEW]) & set(by_trial[base]) & set(by_trial[ORACLE]))
            v = {m: np.array([_value(by_trial[m][t], top5) for t in ts]) for m in
                 (NEW, base, ORACLE)}  # fmt: skip
            ok = np.isfinite(v[NEW]) & np.isfinite(v[base]) & np.isfinite(v[ORACLE])
            if not ok.any():
                continue
            gain = float(np.mean(v[base][ok] - v[ORACLE][ok]))
            got = float(np.mean(v[base][ok] - v[NEW][ok]))
            share = got / gain if gain > 0 else math.nan
            doc[env][f"oracle_gain_over_{base}"] = {"oracle": gain, "arte": got, "share": share,
                                                  "n": int(ok.sum())}  # fmt: skip
            share_txt = f"{share:.2f}" if math.isfinite(share) else "undefined"
            bits.append(
                f"Oracle gain over {label(base)} {gain:+.3f}, ARTE's {got:+.3f}: share "
                f"{share_txt} (n={int(ok.sum())})"
            )
        if bits:
            lines.append(f"- {env}: " + "; ".join(bits) + ".")
    lines.append("")
    return lines, doc


def _reasons(study: _Study, env: str, method: str) -> str:
    c = Counter(str(r.get("reason")) for r in study.by_cell.get((env, method), []))
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "—"


def _paired_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    """Per env (pairs = trials) and over all envs (pairs = env and trial): a table of ARTE's
    paired difference to each baseline, a row per metric; the pooled table's headline rows
    also as bullets (pairs won)."""
    if NEW not in study.methods or len(study.methods) < 2:
        return [], {}
    others = [m for m in study.methods if m != NEW]
    lines: list[str] = []
    doc: dict[str, Any] = {}
    for pooled, title in [(False, env) for env in study.envs] + [(True, "all envs")]:
        cell = "all" if pooled else title
        table: list[str] = []
        bullets: list[str] = []
        for metric in PAIRED_ROWS:
            values = study.paired_values(metric, pooled)
            pairs = sorted({p for (c, p, _) in values if c == cell}, key=str)
            better = "lower" if metric.lower_is_better else "higher"
            row_name = f"{metric.name} ({better} better)"
            rows, every = paired_table(
                values, NEW, others, [cell], pairs, label=label, head="metric",
                cell_label=_constant(row_name), with_se=True, fmt=metric.fmt,
            )  # fmt: skip
            table += rows[2:] if table else rows
            doc.setdefault(title, {})[metric.name] = {m: every[m] for m in others}
            if pooled and metric.name in HEADLINE:
                bullets += pooled_lines(every, NEW, metric.name, label=label, fmt=metric.fmt)
        pair_word = "env and trial" if pooled else "trial"
        lines += ["", f"### ARTE − each baseline, {title} (paired by {pair_word})", "", *table]
        if bullets:
            lines += ["", *bullets]
    return lines, doc


def _constant(text: str) -> Callable[[object], str]:
    """A cell label that names a row whatever its cell."""
    return lambda _cell: text


FIG5_OBSTACLE_HEIGHT_M = 0.25
"""Fig. 5 marks the simulator's rocks taller than this (what the robot cannot drive over: the
constraint-map study's `obstacle_height_m`)."""


@functools.lru_cache(maxsize=8)
def _true_obstacles(env: str, trial: int) -> np.ndarray | None:
    """(M, 2) world (x, y) of the rocks taller than FIG5_OBSTACLE_HEIGHT_M in the online world
    of (env, trial), from the simulator (its truth, for the figure only); None where the
    simulator cannot be imported. Cached per process (a world takes seconds to build)."""
    try:
        from arte.sim import make_world
    except ImportError:  # the marks are optional: no simulator, no marks
        return None
    rocks = make_world(env, "online", trial).terrain.rocks
    pts = [(r.x, r.y) for r in rocks if r.height_m > FIG5_OBSTACLE_HEIGHT_M]
    return np.asarray(pts, np.float64).reshape(-1, 2)


def _fig5(study: _Study, out: Path) -> list[Path]:
    """fig5_<env>.png, in the world frame: for the first trial both the Off and the ARTE run
    finished with their maps, a row per method of the final model's costmap over everything
    the run saw and the planner's map (the fused global costmap it drove on, at the end), each
    with its constraint map, drawn through the run's odom -> world transform at the end; the
    driven trajectory (truth) and the start and goal in the world frame, and the simulator's
    rocks taller than FIG5_OBSTACLE_HEIGHT_M (the true obstacles) as black crosses."""
    from arte.experiments.figures import MapPanel, costmap_panels

    keys = {(s.env, s.method, s.trial): s.key() for s in study.specs}
    paths = []
    for env in study.envs:
        for trial in study.trials:
            recs = {m: study.results.get(keys.get((env, m, trial), "")) for m in ("off", NEW)}
            files = {m: out / str(r["maps"]) for m, r in recs.items() if r and r.get("maps")}
            if len(files) < 2 or not all(f.is_file() for f in files.values()):
                continue
            panels = []
            rocks = _true_obstacles(env, int(trial))
            for m, f in files.items():
                r = recs[m]
                assert r is not None
                ending = "reached the goal" if r.get("success") else str(r.get("reason"))
                name = (
                    f"{label(m)}: {ending}, {_num(r.get('time_s')):.0f} s, "
                    f"{_num(r.get('path_length_m')):.1f} m"
                )
                with np.load(f) as z:
                    to_world = np.asarray(z["odom_to_world"], np.float64)
                    traj = np.asarray(z["true_xy"], np.float64)
                    marks = np.stack([z["start_xy"], z["goal_xy"]]).astype(np.float64)
                    for prefix, what in (
                        ("final", "final model's costmap"),
                        ("planner", "planner's map (driven on)"),
                    ):
                        if f"{prefix}_cost" not in z:
                            continue
                        panels.append(
                            MapPanel(
                                load_costmap(z, prefix),
                                f"{name}\n{what}",
                                traj,
                                marks,
                                to_world,
                                rocks,
                                f"rock > {FIG5_OBSTACLE_HEIGHT_M:g} m (truth)",
                            )
                        )
            title = (
                f"{env} online, trial {trial}, world frame: costmaps after the run (final "
                "model over everything seen; the planner's map); line: driven (truth)"
            )
            paths.append(costmap_panels(panels, out / f"fig5_{env}.png", title, ncols=2))
            break
    return paths


def write_table2(
    results: Mapping[str, Mapping[str, Any]],
    out: str | os.PathLike[str],
    specs: Sequence[Table2Spec] | None = None,
    failures: Mapping[str, str] | None = None,
    command: str = "",
) -> dict[str, Path]:
    """Write `table2.md`, `table2.json` and `fig5_<env>.png` into `out` from the stored run
    records (`results` by key, as the engine returns them). `specs` are the requested runs
    (default: those of the results); a requested run without a result is counted as missing,
    one in `failures` (key -> error) as failed, and every cell says how many trials it holds."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    study = _Study(results, specs, failures)
    trials_txt = ", ".join(str(t) for t in study.trials) or "none"
    lines = [
        "# Table II in simulation: PMI of start-to-goal navigation (lower is better)",
        "",
        f"Runs finished: {len(study.results)} of {len(study.specs)}; failed: "
        f"{sum(1 for k in study.missing if k in study.failures)}; not run yet: "
        f"{sum(1 for k in study.missing if k not in study.failures)}. Trials: {trials_txt}. "
        "Each cell: mean (sample std) over the trials that finished; n=k where fewer than "
        "requested; bold: the best mean of the row.",
        "",
        "Protocol (docs/table2.md): per trial (= seed) the Off model learns 500 offline samples "
        "of the env; FT, ER, MIR and ARTE (ERU) start from it and first learn 500 online samples "
        "of the online world, then drive start to goal in it (RRTx + MPPI), learning on; Mean "
        "is the equal-weight C_n rule; Off stays frozen. PMI over the whole drive, timeouts "
        "included (see the success rate).",
    ]
    for env in study.envs:
        lines += ["", f"## {env}", "", *_metric_table(study, env, PMI_ROWS)]
    lines += ["", "## Navigation", ""]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, NAV_ROWS)]
        lines.append(
            "| endings | " + " | ".join(_reasons(study, env, m) for m in study.methods) + " |"
        )
        lines.append("")
    cm_lines, cm_doc = _costmap_lines(study)
    lines += [
        "## Costmap against the probe's felt cost after the run",
        "",
        "Places chosen from the trial before any model ran; truth on the class scale of the "
        "trial's Off bins (Mean's cost is the C_n average: its MAE is not on that scale). "
        "`final`: the final model over everything the run saw; `planner`: the fused global "
        "costmap the planner had at the end. Pooled over the trials (bootstrap stratified by "
        "trial); lethal places score as the top cost, unknown ones are excluded.",
        "",
        *cm_lines,
        "",
        "Per trial (mean (std) over the trials of each run's own score):",
        "",
    ]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, COSTMAP_ROWS), ""]
    lines += [
        "## Model accuracy after the run, on samples never learned from",
        "",
        "The online (adaptation) and offline (forgetting) tours of the held-out world (seed "
        "trial + 1) of the same env; C_r class accuracy (higher is better) and MAE of the "
        "expected cost on the class scale (lower is better). Mean: its C_n average read on "
        "the class scale.",
        "",
    ]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, ACCURACY_ROWS), ""]
    route_lines, route_doc = _route_lines(study)
    lines += route_lines
    paired, paired_doc = _paired_lines(study)
    if paired:
        lines += [
            "## Paired differences: ARTE − each baseline, by trial",
            "",
            "Same trial = same worlds, seeds, Off model, planner and tracker seeds. Each cell: "
            "mean difference ± its standard error (n = pairs both finished). PMI, time, path "
            "length and MAE: lower is better (a negative difference favours ARTE); success, "
            "Spearman and accuracy: higher is better.",
            *paired,
            "",
        ]
    if study.missing:
        lines += ["## Runs without a result", ""]
        for key in study.missing:
            err = study.failures.get(key)
            last = err.strip().splitlines()[-1] if err and err.strip() else ""
            lines.append(f"- {key}: " + (f"failed: {last}" if err is not None else "not run yet"))
        lines.append("")
    walls = [_get(r, ("wall_s", "total")) for r in study.results.values()]
    if study.results:
        arr = _finite(walls)
        lines += [
            f"Wall time per run: mean {arr.mean():.0f} s, max {arr.max():.0f} s "
            f"({len(arr)} runs, one CPU each).",
            "",
        ]
    lines += [
        "Command (re-run it to complete or resume the study; finished runs are skipped):",
        "",
        "```sh",
        command or "(not recorded)",
        "```",
        "",
    ]
    figs = _fig5(study, d)
    if figs:
        lines += ["Fig. 5: " + ", ".join(f"[{p.name}]({p.name})" for p in figs), ""]
    md = atomic_write_text(d / "table2.md", "\n".join(lines))

    def cell_doc(rows: Sequence[Metric]) -> dict[str, Any]:
        return {
            env: {
                metric.name: {
                    label(m): _summary(study.values(env, m, metric)) for m in study.methods
                }
                for metric in rows
            }
            for env in study.envs
        }

    doc = {
        "command": command,
        "total_runs": len(study.specs),
        "finished_runs": len(study.results),
        "failed": {k: v for k, v in study.failures.items() if k in study.missing},
        "not_run": [k for k in study.missing if k not in study.failures],
        "table2": cell_doc(PMI_ROWS),
        "navigation": cell_doc(NAV_ROWS),
        "costmap": {"pooled": cm_doc, "per_trial": cell_doc(COSTMAP_ROWS)},
        "accuracy": cell_doc(ACCURACY_ROWS),
        "paired_differences": paired_doc,
        "routes": route_doc,
        "runs": [study.results[s.key()] for s in study.specs if s.key() in study.results],
    }
    js = atomic_write_text(d / "table2.json", json.dumps(_clean(doc), indent=1))
    return {"md": md, "json": js, **{p.stem: p for p in figs}}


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
    that parallel runs do not collect the same set at once."""
    from arte.experiments.learnability import collect_sets

    by_dir: dict[tuple[str, int], set[tuple[str, int]]] = {}
    for s in specs:
        by_dir.setdefault((s.cache_dir, s.set_size), set()).update(
            {(s.env, s.trial), (s.env, s.holdout_seed)} if s.heldout else {(s.env, s.trial)}
        )
    for (cache, n), pairs in by_dir.items():
        for env in sorted({e for e, _ in pairs}):
            seeds = sorted({t for e, t in pairs if e == env})
            collect_sets([env], ["offline", "online"], seeds, n, cache, workers, progress)


def run_study(
    specs: Sequence[Table2Spec],
    out: str | os.PathLike[str],
    workers: int = 1,
    ray_address: str | None = None,
    command: str = "",
    progress: bool = True,
    report: Callable[[str], None] | None = None,
) -> dict[str, Result]:
    """Run the specs the store in `out` lacks on the sweep engine and rewrite the report after
    every run; returns every stored result by key. The report is written even when some runs
    fail (they are listed in it); then `SweepError` is raised."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    specs = [s if s.out_dir is not None else replace(s, out_dir=str(d)) for s in specs]
    results = store(d).finished(specs)
    write_table2(results, d, specs, command=command)

    def done(spec: Table2Spec, record: Result) -> None:
        results[spec.key()] = record
        write_table2(results, d, specs, command=command)

    def tag(spec: Table2Spec, record: Result) -> str:
        top5 = _get(record, ("pmi", "top5", "z"))
        return f"{spec.key()}: {record.get('reason')}, PMI-Top5% z {top5:.3f}"

    try:
        return run_sweep(
            specs, run_table2, store(d), workers=workers, ray_address=ray_address,
            progress=progress, on_result=done, label=tag, report=report,
        )  # fmt: skip
    except SweepError as exc:
        write_table2(results, d, specs, failures=exc.failures, command=command)
        raise


def iter_records(out: str | os.PathLike[str]) -> Iterator[Result]:
    """Every stored run record in `<out>/runs` (for a report from what is there)."""
    for p in sorted((Path(out) / "runs").glob("*.json")):
        try:
            yield json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"{p}: not a run record ({exc})") from exc


__all__ = [
    "ENVS",
    "ORACLE",
    "RESULT_VERSION",
    "STUDY_METHODS",
    "Table2Spec",
    "band_costs",
    "cached_truth",
    "load_costmap",
    "model_accuracy",
    "prepare_cache",
    "route_band",
    "run_study",
    "run_table2",
    "store",
    "study_specs",
    "write_table2",
]
