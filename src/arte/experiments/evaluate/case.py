"""One case of `arte evaluate` (an env and a seed): what it runs (`EvalConfig`), what it
measured (`CaseResult`) and the run itself (`run_case`, the package docstring's steps 1-5 but
the pooling)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.limits import check_seed, check_study_sizes, check_threads
from arte.core.types import PointCloud, Pose
from arte.pipeline.methods import METHODS
from arte.pipeline.methods import method as method_of
from arte.runners.truth import (
    choose_places,
    probe_truth,
    read_places,
    truth_levels,
    world_grid_map,
)
from arte.sweep.records import JsonObject, decode, encode_object


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """What `evaluate` runs.

    Attributes:
        envs, seeds, methods: the grid.
        offline_samples: samples of the offline tour (the Off model's data).
        online_samples: samples of the online drive every method learns from.
        places_per_env: places scored per env and seed (a multiple of 10: five strata, half on
            and half off the routes).
        n_boot: bootstrap resamples of the intervals.
        workers: cases at once: 1 in this process, more as Ray tasks on a local cluster of
            that many CPUs (`arte.sweep.run_study`).
        cache_dir: where the offline samples are cached (shared with `arte sim learnability`).
    """

    envs: tuple[str, ...] = ("env1", "env2", "env3")
    seeds: tuple[int, ...] = (0, 1, 2)
    methods: tuple[str, ...] = METHODS
    offline_samples: int = 500
    online_samples: int = 500
    places_per_env: int = 60
    n_boot: int = 2000
    workers: int = 1
    cache_dir: str = "runs/cache"

    def __post_init__(self) -> None:
        bad = [m for m in self.methods if m not in METHODS]
        if bad:
            raise InputError(f"unknown methods {bad}; known: {', '.join(METHODS)}")
        if self.places_per_env < 10 or self.places_per_env % 10:
            raise InputError(f"places_per_env must be a multiple of 10, got {self.places_per_env}")
        if self.online_samples < 10 or self.offline_samples < 20:
            raise InputError("need at least 10 online and 20 offline samples")
        check_study_sizes("EvalConfig", self)
        for seed in self.seeds:
            check_seed("EvalConfig", "seeds", seed)
        check_threads("EvalConfig", "workers", self.workers)
        from arte.sim.envs import get_env

        for e in self.envs:
            get_env(e)


@dataclass(slots=True)
class CaseResult:
    """One (env, seed): the places, their truth and every method's prediction there."""

    env: str
    seed: int
    places: np.ndarray
    strata: list[str]
    truth_raw: np.ndarray
    truth_level: np.ndarray  # class scale, +inf = lethal
    pred: dict[str, np.ndarray] = field(default_factory=dict)  # NaN = unknown
    pred_lethal: dict[str, np.ndarray] = field(default_factory=dict)
    samples_online: int = 0
    drive_s: float = 0.0
    costmaps: dict[str, Costmap | Pose] = field(default_factory=dict)  # and "_odom_to_world"
    trajectory: np.ndarray | None = None  # world frame (truth), for pictures
    steps: dict[str, list[tuple[float, float]]] = field(default_factory=dict)  # (loss, entropy)
    offline_costs: np.ndarray | None = None
    online_costs: np.ndarray | None = None
    off_losses: tuple[float, ...] = ()
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> JsonObject:
        """The case without its costmaps, pictures and drive, through the records' codec
        (NaN: null, +inf: "inf")."""
        return encode_object(self, only=("env", "seed", "places", "strata", "truth_raw",
            "truth_level", "pred", "pred_lethal", "samples_online", "timings_s"))  # fmt: skip

    @classmethod
    def from_json(cls, d: object) -> CaseResult:
        """What `to_json` wrote (for scoring; no costmaps: the fields it leaves out at their
        defaults)."""
        return decode(cls, d)


def run_case(
    env: str,
    seed: int,
    config: EvalConfig,
    progress: Callable[[str, float, float], None] | None = None,
    keep_costmaps: bool = False,
    reuse: CaseResult | None = None,
) -> CaseResult:
    """Everything of one env and seed (the module docstring's steps 1-5 but the pooling).
    `reuse`: a stored case of this env and seed: its truth is taken instead of probing, its
    methods' predictions kept, and only `config.methods` it lacks are computed."""
    from arte.costmap.build import mean_costmap, model_costmap
    from arte.pipeline.arte import Arte, configure_threads
    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import make_model, train_offline
    from arte.runners.samples import collect_sets
    from arte.runners.tour import ROAM_GOAL_RADIUS_M, drive, roam_path, robot_geometry
    from arte.sim import make_world
    from arte.supervision.generator import Sample

    say = progress or (lambda stage, done, total: None)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    def lap(stage: str) -> None:
        timings[stage] = round(time.perf_counter() - t0 - sum(timings.values()), 1)

    world = make_world(env, "online", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    geo = robot_geometry(world)
    base = ArteConfig(seed=seed)
    base = replace(base, robot=geo)
    configure_threads(base)
    places, strata = choose_places(world.routes, config.places_per_env, seed)

    # Truth first: it does not depend on any model.
    if reuse is not None:
        truth = reuse.truth_raw
    else:
        say(f"{env} s{seed}: probing", 0, len(places))
        truth = probe_truth(
            world, places, base, progress=lambda d, n: say(f"{env} s{seed}: probing", d, n)
        )

    lap("probe")
    # The Off model from the offline tour (cached samples).
    say(f"{env} s{seed}: offline tour", 0, 1)
    sets = collect_sets([env], ["offline"], [seed], config.offline_samples, config.cache_dir)
    s_off = sets[(env, "offline", seed)]
    off = train_offline(s_off.to_samples(), base)
    say(f"{env} s{seed}: offline tour", 1, 1)

    lap("offline")
    # One online drive; the stream recorded cycle by cycle.
    recorder = Arte(replace(base, method="mean"))
    gmap = world_grid_map(world)
    per_cycle: list[list[Sample]] = []
    path = roam_path(world)
    seen = 0

    def on_scan(pc: PointCloud) -> None:
        gmap.insert(pc)

    say(f"{env} s{seed}: online drive", 0, config.online_samples)
    log = None
    for _ in range(3):
        log = drive(
            world,
            recorder,
            path,
            max_samples=config.online_samples,
            learn=False,
            progress=lambda n: say(f"{env} s{seed}: online drive", n, config.online_samples),
            on_scan=on_scan,
            on_cycle=lambda new: per_cycle.append(new),
        )
        seen = recorder.samples_seen
        if seen >= config.online_samples or log.reason != "path_end":
            break
        path = list(reversed(path))
    assert log is not None
    lap("online drive")
    odom_to_world = world.odom_to_world()
    lay, cn, lethal = gmap.cost_inputs()
    known = lay.known
    odom_places = odom_to_world.inverse().transform_points(
        np.column_stack([places, np.zeros(len(places))])
    )[:, :2]

    truth_level = truth_levels(truth, off.bins)
    result = CaseResult(
        env, seed, places, strata, truth, truth_level, samples_online=seen,
        drive_s=log.sim_time_s,
        trajectory=np.array([p.position[:2] for p in log.poses]),
        offline_costs=s_off.costs,
        online_costs=np.array([x.cost for cyc in per_cycle for x in cyc]),
        off_losses=off.losses,
    )  # fmt: skip

    if reuse is not None:
        result.pred.update(reuse.pred)
        result.pred_lethal.update(reuse.pred_lethal)
    # Every method's model after the same stream, then its footprint costmap.
    for method in config.methods:
        if method in result.pred:
            continue
        say(f"{env} s{seed}: {method}", 0, 1)
        cfg = replace(base, method=method)
        if not method_of(method).needs_offline:
            cm = mean_costmap(cn, known, lethal, lay.spec, cfg.costmap)
        else:
            model = make_model(cfg)
            model.load_state_dict(off.model_state)
            if method_of(method).learns:
                learner = Arte(cfg, off)
                for new in per_cycle:
                    if new:
                        learner.add_samples(new)
                    learner.process()
                assert learner.model is not None
                model = learner.model
                result.steps[method] = [(st.loss, st.entropy) for st in learner.steps]
            cm = model_costmap(model, cn, known, lethal, lay.spec, cfg.costmap)
        pred, plethal = read_places(cm, odom_places)
        result.pred[method] = pred
        result.pred_lethal[method] = plethal
        if keep_costmaps:
            result.costmaps[method] = cm
        say(f"{env} s{seed}: {method}", 1, 1)
    if keep_costmaps:
        result.costmaps["_odom_to_world"] = odom_to_world
    lap("methods")
    result.timings_s = timings
    return result
