"""`arte evaluate`: every method's costmap after its online drive, scored against the truth.

Protocol, per environment and seed:

1. **Places, chosen before any model runs**: `places_per_env` places from the seed alone, the
   same number in each of five strata (the north band, the gap north of the centre, the centre
   band, the gap south of it, the south band), each stratum drawn half on its route's line (within
   0.6 m) and half off it (1.5-3 m away: terrain the robot saw but never drove), away from the
   world's edge. Lethal places (rocks) are kept: the probe's +inf scores as the top cost.
2. **Truth**: the probe drives the robot across each place in a copy of the online world
   (heading = the costmap's heading convention, mapped to the world) and measures C_r over the
   0.5 m the wheels cross (the label's own window and measure): the felt cost, never given to
   ARTE.
3. **Off model**: the offline tour of the seed (500 samples by default), its C_r classes and the
   Off model (`pipeline.train_offline`).
4. **One online drive**: ARTE's scripted tour of the online condition until `online_samples`
   samples; the map, the samples and the costmap in the odometry frame. The tour does not depend
   on the costmap, so every method sees the same stream: each learning method replays it with the
   live loop's batching (the samples of each cycle queued, then one `process()`), which gives the
   live loop's weights exactly (tested).
5. **Scores**: each method's footprint costmap over the map of everything seen online, read at
   the places mapped into the odometry frame with the simulator's odom -> world transform at the
   end of the drive; on the class scale (the truth's class under the Off bins, over K - 1);
   Spearman and MAE with bootstrap 95 % intervals per env and pooled (stratified by env and
   seed). Mean's cost is the C_n average, not a class: its MAE is not comparable.

Resuming (issue 31): each finished case is kept in `<out>/cases/` the moment it is done
(atomically), and a rerun with the same env, seed and sizes reuses it. A rerun with more
`methods` computes only the missing methods' predictions (the online drive again, the same
stream, but not the probe: the case's truth is reused) and keeps the others; a case file that
cannot be read (cut short, not UTF-8, not a case of that env and seed) is reported by name
and its case recomputed: the file holds nothing usable.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_text
from arte.core.limits import check_seed, check_study_sizes, check_threads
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
        workers: processes, one (env, seed) each.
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
    costmaps: dict[str, Any] = field(default_factory=dict)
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

    def on_scan(pc: Any) -> None:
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
    lay = gmap.layers()
    cn, known, lethal = gmap.nature_cost(lay), lay.known, gmap.constraint_mask(lay)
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


def _run_case_job(args: tuple[str, int, EvalConfig, CaseResult | None]) -> CaseResult:
    env, seed, config, reuse = args
    return run_case(env, seed, config, reuse=reuse)


def read_case(path: Path, env: str, seed: int, places: int) -> CaseResult:
    """The case stored in `path` for `env` and `seed` with `places` places; InputError naming
    the file and what is wrong when it is not one (cut short, not UTF-8, another case)."""
    try:
        case = CaseResult.from_json(json.loads(path.read_bytes().decode("utf-8")))
        if (case.env, case.seed) != (env, seed):
            raise ValueError(f"a case of {case.env} seed {case.seed}")
        n = len(case.places)
        if n != places or len(case.truth_raw) != n or len(case.truth_level) != n:
            raise ValueError(f"{n} places, not {places}")
        for m, p in case.pred.items():
            if len(p) != n or len(case.pred_lethal.get(m, ())) != n:
                raise ValueError(f"method {m}: not a prediction per place")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"{path}: not a readable case ({type(exc).__name__}: {exc})") from None
    return case


def score_cases(
    cases: Sequence[CaseResult], config: EvalConfig, constraint: bool = True
) -> list[Any]:
    """PlaceScores per method and env (all seeds of it) and pooled. `constraint=False` scores
    the cost layer alone (the model's estimate), ignoring the constraint map's lethal cells."""
    from arte.experiments.data.scoring import POOLED, score

    out = []
    for method in config.methods:
        for env in [*config.envs, POOLED]:
            sel = [c for c in cases if env == POOLED or c.env == env]
            if not sel:
                continue
            pred = np.concatenate([c.pred[method] for c in sel])
            lethal = np.concatenate([c.pred_lethal[method] for c in sel])
            if not constraint:
                lethal = np.zeros_like(lethal)
            truth = np.concatenate([c.truth_level for c in sel])
            groups = np.concatenate([[f"{c.env}/{c.seed}"] * len(c.places) for c in sel])
            measured = ~np.isnan(truth)  # unmeasured places: counted in the notes
            pred, lethal, truth, groups = (
                pred[measured],
                lethal[measured],
                truth[measured],
                groups[measured],
            )
            out.append(score(method, env, pred, lethal, truth, groups=groups, n_boot=config.n_boot))
    return out


def evaluate(
    config: EvalConfig,
    out_dir: str | Path,
    progress: Callable[[str, float, float], None] | None = None,
    command: str = "",
    report: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every (env, seed) case not kept in `<out>/cases/` (or the methods a kept case
    lacks), score, and write scores.md / .json / .png and cases.json. `report` gets the
    messages on damaged case files (default: stderr)."""
    from arte.experiments.data.scoring import write_report

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    probe = out / ".write-test"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"cannot write to --out {out}: {exc}") from exc
    # Each finished case is kept in DIR/cases/ (a rerun with the same settings resumes).
    case_dir = out / "cases"
    case_dir.mkdir(exist_ok=True)
    tag = f"off{config.offline_samples}-on{config.online_samples}-p{config.places_per_env}"

    def case_file(e: str, s: int) -> Path:
        return case_dir / f"{e}-s{s}-{tag}.json"

    def keep(case: CaseResult) -> CaseResult:
        atomic_write_text(case_file(case.env, case.seed), json.dumps(case.to_json()))
        return case

    if report is None:
        from rich.console import Console

        console = Console(stderr=True)

        def report(msg: str) -> None:
            console.print(msg, markup=False, highlight=False, soft_wrap=True)

    jobs = [(e, s) for e in config.envs for s in config.seeds]
    say = progress or (lambda stage, done, total: None)
    cases: list[CaseResult] = []
    todo: list[tuple[str, int, EvalConfig, CaseResult | None]] = []
    for e, s in jobs:
        path = case_file(e, s)
        if not path.exists():
            todo.append((e, s, config, None))
            continue
        try:
            case = read_case(path, e, s, config.places_per_env)
        except InputError as exc:
            report(f"recomputing {e} seed {s}: {exc}")
            todo.append((e, s, config, None))
            continue
        if all(m in case.pred for m in config.methods):
            cases.append(case)
        else:
            todo.append((e, s, config, case))  # only the methods it lacks
    say("cases", len(cases), len(jobs))
    if config.workers > 1 and len(todo) > 1:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(config.workers, mp_context=ctx) as pool:
            for case in pool.map(_run_case_job, todo):
                cases.append(keep(case))
                say("cases", len(cases), len(jobs))
    else:
        for e, s, _, reuse in todo:
            cases.append(keep(run_case(e, s, config, progress, reuse=reuse)))
            say("cases", len(cases), len(jobs))
    order = {(e, s): k for k, (e, s) in enumerate(jobs)}
    cases.sort(key=lambda c: order[(c.env, c.seed)])
    unmeasured = sum(int(np.isnan(c.truth_level).sum()) for c in cases)
    scores = score_cases(cases, config)
    notes = [
        f"{len(config.envs)} env(s) x {len(config.seeds)} seed(s); {config.places_per_env} places "
        "per env and seed, chosen from the seed before any model ran (five strata, half on and "
        "half off the routes); lethal places scored as the top cost, never dropped.",
        f"Off model on {config.offline_samples} offline samples; every method after the same "
        f"online stream of >= {min(c.samples_online for c in cases)} samples.",
        "Truth: the probe's C_r over the 0.5 m the wheels cross, online condition, on the class "
        "scale of the Off bins. Mean's cost is the C_n average: its MAE is not on that scale.",
        "95 % intervals: percentile bootstrap over places (pooled: stratified by env and seed).",
        f"Places the probe could not measure (too few IMU samples even over 1 m), left out of "
        f"every method's score alike: {unmeasured}.",
    ]
    if command:
        notes.insert(0, f"Command: `{command}`")
    paths = write_report(scores, out, "Costmaps against the felt cost (arte evaluate)", notes)
    # The cost layer alone: what the model estimates, without the constraint map's lethal cells
    # (the constraint map marks vegetation taller than 0.25 m too, which the robot drives through).
    cost_only = score_cases(cases, config, constraint=False)
    write_report(
        cost_only, out / "cost_only",
        "The cost layer alone (constraint map ignored) against the felt cost", notes,
    )  # fmt: skip
    atomic_write_text(
        out / "cases.json",
        json.dumps({"command": command, "cases": [c.to_json() for c in cases]}),
    )
    return {"scores": [s.to_json() for s in scores], "paths": {k: str(v) for k, v in paths.items()}}
