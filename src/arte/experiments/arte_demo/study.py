"""The demo on the sweep engine: its two runs (Off's drive and ARTE's) are Table II runs
(`Table2Spec`, `run_table2`) stored in `<out>/runs/`; `DemoStudy` writes Table II's report of
them and the demo's own (`report.demo_report`) after every run, and `run_demo` runs it through
`arte.sweep.run_study`, after the tours and the truth."""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from arte.core.errors import ConfigError, DependencyError
from arte.core.threads import sharing_cores
from arte.experiments.arte_demo.report import (
    DEMO_METHODS,
    LABELS,
    DemoReport,
    demo_report,
    write_demo_report,
)
from arte.experiments.table2 import StoredRun, Table2Spec, Table2Study, run_table2
from arte.pipeline.arte import configure_threads
from arte.pipeline.config import ArteConfig
from arte.runners.samples import cache_path, cached_offline_model, collect_one
from arte.runners.tour import robot_geometry
from arte.runners.truth import cached_truth
from arte.sweep import Result, ResultStore, Standing, run_study

Progress = Callable[[str, float, float], None]
"""progress(stage, done, total)"""

Event = tuple[str, str, float, float]
"""(method, stage, done, total): a drive's progress, sent from the process that runs it."""

STAGES = {"online": "learning the online tour", "drive": "driving (simulated s)"}


class Events(Protocol):
    """Where a run sends its progress events (`put`)."""

    def put(self, item: Event) -> None: ...


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo wrote its outputs and its headline figures."""

    out_dir: Path
    report: DemoReport


def _show(event: Event, say: Progress) -> None:
    method, stage, done, total = event
    say(f"{LABELS.get(method, method)}: {STAGES[stage]}", done, total)


@dataclass(frozen=True, slots=True)
class _Direct:
    """The events of runs in this process: straight to the bars."""

    say: Progress

    def put(self, item: Event) -> None:
        _show(item, self.say)


def drive(events: Events | None, spec: Table2Spec) -> Result:
    """The study's run function: `run_table2(spec)`, its progress sent to `events` (each stage
    at most every 0.2 s wall, and its end)."""
    if events is None:
        return run_table2(spec)
    sent: dict[str, float] = {}

    def progress(stage: str, done: float, total: float) -> None:
        now = time.monotonic()
        if done < total and now - sent.get(stage, -math.inf) < 0.2:
            return
        sent[stage] = now
        events.put((spec.method, stage, done, total))

    return run_table2(spec, progress)


@dataclass(slots=True)
class DemoStudy:
    """The demo on the sweep engine (a `sweep.Study`): Table II's store and report in `out`
    (`Table2Study`) and the demo's report beside it, written once both drives are stored.

    Attributes:
        out: the demo's folder.
        specs: its two runs (Off's, then ARTE's).
        command: the command line the reports name.
        events: where the runs send their progress (None: nowhere).
        walls: wall seconds so far ("tours_and_truth" before the study; "drives" and "total"
            at each report).
        t_start: `time.perf_counter()` when the demo started.
        report: the demo's report, once written.
    """

    out: Path
    specs: tuple[Table2Spec, ...]
    command: str = ""
    events: Events | None = None
    walls: dict[str, float] = field(default_factory=dict)
    t_start: float = field(default_factory=time.perf_counter)
    t_drives: float = math.nan
    report: DemoReport | None = None

    @property
    def table2(self) -> Table2Study:
        return Table2Study(self.out, self.specs, self.command)

    def prepare(self, specs: Sequence[Table2Spec]) -> None:
        """Nothing to check (`run_demo` collected the tours and the truth); the drives' wall
        time starts here."""
        self.t_drives = time.perf_counter()

    def store(self) -> ResultStore:
        """Table II's: `<out>/runs/<key>.json`."""
        return self.table2.store()

    def run_fn(self) -> Callable[[Table2Spec], Result]:
        """`drive`, its events to `events`."""
        return functools.partial(drive, self.events)

    def label(self, spec: Table2Spec, record: Result) -> str:
        return self.table2.label(spec, record)

    def write_report(self, standing: Standing) -> None:
        """Table II's report of the stored runs (table2.md, Fig. 5), and, once both drives
        are stored, the demo's (report.json, report.md)."""
        self.table2.write_report(standing)
        if standing.missing:
            return
        now = time.perf_counter()
        walls = {**self.walls, "drives": now - self.t_drives, "total": now - self.t_start}
        runs = {k: StoredRun.from_json(r, k).run for k, r in standing.results.items()}
        self.report = demo_report(self.specs, runs, walls, self.command, self.out)
        write_demo_report(self.report, self.out)


def _truth(env: str, seed: int, places: int, cache_dir: str) -> int:
    from arte.sim import make_world  # the simulator (MuJoCo): only to build a world

    cfg = ArteConfig(robot=robot_geometry(make_world(env, "online", seed)))
    return len(cached_truth(env, seed, places, cfg, cache_dir)[2])


def _off_model(env: str, seed: int, samples: int, cache_dir: str) -> int:
    """Train (or read) the Off model of the demo's drives as `run_table2` asks for it: the
    same settings and threads, so the drives read this one (`runners.samples.off_model_path`)."""
    cfg = ArteConfig(seed=seed)
    configure_threads(cfg)
    off = cached_offline_model(env, seed, cfg, samples=samples, cache_dir=cache_dir, first=samples)
    return off.samples


def _wait(jobs: Sequence[Future[object]], tick: Callable[[int], None]) -> None:
    tick(0)
    for done, f in enumerate(jobs, 1):
        f.result()  # re-raises a failed job's error
        tick(done)


@contextmanager
def _ray_events(say: Progress, workers: int) -> Iterator[Events]:
    """A Ray cluster of `workers` CPUs for the drives (the sweep joins it), and a Ray queue
    for their events, drained to the bars by a thread of this process until the end."""
    try:
        import ray
        from ray.util.queue import Empty, Queue
    except ImportError as exc:
        raise DependencyError(
            "the demo's drives run in parallel on Ray (--workers 1: one after the other): "
            "pip install -c constraints.txt -e '.[ocl]'"
        ) from exc
    owned = not ray.is_initialized()
    if owned:
        with sharing_cores(workers):  # each drive's loop its share of the cores
            ray.init(num_cpus=workers, include_dashboard=False)
    try:
        queue = Queue(actor_options={"num_cpus": 0})
        stop = threading.Event()

        def drain() -> None:
            while True:
                try:
                    _show(queue.get(timeout=0.2), say)
                except Empty:
                    if stop.is_set():
                        return

        thread = threading.Thread(target=drain, daemon=True)
        thread.start()
        try:
            yield queue
        finally:
            stop.set()
            thread.join()
    finally:
        if owned:
            ray.shutdown()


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
    """Run the demo (the package docstring); returns the report. `samples`: the size of each
    tour (the Off model's samples and ARTE's online samples); `workers`: the tours and the
    truth in that many processes (at most 3), and the two drives at once as Ray tasks when 2
    or more (1: one after the other in this process). A drive already stored in `<out>/runs/`
    (the same spec) is not driven again."""
    import multiprocessing

    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    specs = tuple(
        Table2Spec(
            env, m, seed, offline_samples=samples, online_samples=samples, set_size=samples,
            max_time_s=max_time_s, places=places, n_boot=n_boot, heldout=False, prior="tour",
            cache_dir=str(cache), out_dir=str(out),
        )
        for m in DEMO_METHODS
    )  # fmt: skip
    say = progress or (lambda stage, done, total: None)

    # 1. the tours and the truth, in parallel
    tours = [
        (env, cond, seed, samples, str(cache_path(cache, env, cond, seed, samples)))
        for cond in ("offline", "online")
    ]
    todo = [t for t in tours if not Path(t[4]).is_file()]
    ctx = multiprocessing.get_context("spawn")
    with (
        sharing_cores(min(workers, 3)),
        ProcessPoolExecutor(min(workers, 3), mp_context=ctx) as pool,
    ):
        jobs: list[Future[object]] = [pool.submit(collect_one, t) for t in todo]
        jobs.append(pool.submit(_truth, env, seed, places, str(cache)))
        say("tours and truth", 0, len(jobs) + 1)
        if todo and todo[0][1] == "offline":
            jobs[0].result()  # the Off model needs the offline tour
        # the Off model both drives start from, trained once while the truth is probed
        # (kept beside the set: the drives read it, `cached_offline_model`)
        jobs.append(pool.submit(_off_model, env, seed, samples, str(cache)))
        _wait(jobs, lambda k: say("tours and truth", k, len(jobs)))
    walls = {"tours_and_truth": time.perf_counter() - t_start}
    from arte.sim import make_world
    from arte.sim.preview import draw_preview

    for cond in ("offline", "online"):  # the two conditions' pictures
        draw_preview(make_world(env, cond, seed), out / f"env_{cond}.png")

    # 2.-3. learn, then drive, one run per method (run_study: Ray tasks when workers > 1)
    drives = min(workers, len(specs))
    study = DemoStudy(out, specs, command, walls=walls, t_start=t_start)
    if drives == 1:
        study.events = _Direct(say)
        run_study(study, specs, progress=False)
    else:
        with _ray_events(say, drives) as events:
            study.events = events
            run_study(study, specs, workers=drives, progress=False)
    assert study.report is not None  # written once both drives are stored
    return DemoResult(out, study.report)
