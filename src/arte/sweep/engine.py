"""The sweep engine every study uses: a spec per run, a run function, a result store, resume.

A study describes each run by a *spec*: any object with

- `key() -> str`: the run's name, unique in the sweep and safe as a file name stem
  (letters, digits and `._=+-` only);
- `identity() -> dict`: the JSON-able fields that fully determine the result (not the device,
  thread count or data folder that only decide how fast or where it runs).

and gives a *run function* `run_fn(spec) -> dict` (JSON-able) that does one run. `run_sweep`
runs every spec whose result is not yet in the `ResultStore`, in order, and writes each result
the moment it arrives, so an interrupted sweep loses at most its runs in flight and the same call
resumes it.

The store (`arte.sweep.store`) keeps one JSON file per run and resumes from it; two sweeps
on one store never compute a run twice (its docstring says how).

Where runs go: `workers = 1` and no `ray_address`: in this process, one after another;
`workers > 1`: Ray tasks on a local cluster of `workers` CPUs (one CPU per run); `ray_address`:
Ray tasks on that existing cluster (the results still come back to this process, which writes
them). Ray is optional and imported only then.

Errors: a run that raises, or whose result cannot be stored (not a dict, not JSON-able, a
write that fails), does not stop the sweep. Its error is reported at once, nothing is stored
for it (the next sweep retries it), the other runs go on, and at the end `run_sweep` raises
`SweepError` naming every failed key and its error, after every successful result is stored.
A 'partial' record (sound, short of what its spec asks) is run again, reported as completed.
`KeyboardInterrupt` stops the sweep at once (the stored results stay).

A study on the engine is a `Study`: its store, its run function, a progress tag and a report.
`run_study` is the glue every study shares: it writes the report from what is stored before
any run, rewrites it after each new result, and when some runs failed writes it once more with
their errors before it raises `SweepError`; the report sees where the runs stand as a
`Standing`, whose `missing_lines` and `missing_doc` every study puts in its report, so that
every study reports a failed or not yet run run the same way.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Generator, Sequence
from contextlib import closing
from dataclasses import dataclass
from typing import Any, Protocol

from arte.core.errors import ConfigError, DependencyError
from arte.core.threads import sharing_cores
from arte.sweep.store import (
    Lookup,
    NewerRecordError,
    Result,
    ResultStore,
    RunLock,
    S,
    S_contra,
    Spec,
    SweepError,
    check_key,
)


def _ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise DependencyError(
            "a sweep with workers > 1 or a Ray address runs on Ray: "
            "pip install -c constraints.txt -e '.[ocl]'"
        ) from exc
    return ray


@dataclass(frozen=True, slots=True)
class _Failure:
    """The traceback of a run that raised."""

    text: str


@dataclass(frozen=True, slots=True)
class _Busy:
    """The run is locked by another sweep (`who` holds it)."""

    who: str


@dataclass(frozen=True, slots=True)
class _Reused:
    """The run was finished by another sweep meanwhile: its stored record."""

    record: Result


@dataclass(frozen=True, slots=True)
class _Newer:
    """A record of a newer version appeared meanwhile (`reason`); it is kept."""

    reason: str


Gate = Callable[[Any], _Failure | _Busy | _Reused | _Newer | None]
"""`gate(spec)` just before a run goes out: None to run it (its lock now held), or what to
report instead."""


def _run_local(
    specs: Sequence[S], run_fn: Callable[[S], Result], gate: Gate
) -> Generator[tuple[S, Any], None, None]:
    """(spec, result or the error text, or the gate's verdict), one run after another in this
    process."""
    for spec in specs:
        verdict = gate(spec)
        if verdict is not None:
            yield spec, verdict
            continue
        try:
            yield spec, run_fn(spec)
        except Exception:
            yield spec, _Failure(traceback.format_exc())


def _call(run_fn: Callable[[S], Result], spec: S) -> Result:
    """A Ray task's body: `run_fn(spec)` (Ray takes functions only, so a partial goes as an
    argument)."""
    return run_fn(spec)


def _run_ray(
    specs: Sequence[S],
    run_fn: Callable[[S], Result],
    workers: int,
    ray_address: str | None,
    gate: Gate,
) -> Generator[tuple[S, Any], None, None]:
    """(spec, result or the error text, or the gate's verdict) as Ray tasks finish, one CPU per
    task, as many in flight as the cluster has CPUs (each gated as it is submitted). Starts a
    local cluster of `workers` CPUs, or joins `ray_address`; a cluster this call started or
    joined is shut down at the end, one the caller had already initialised is left running."""
    ray = _ray()
    owned = not ray.is_initialized()
    if owned and ray_address is not None:
        ray.init(address=ray_address)
    elif owned:
        with sharing_cores(workers):  # each task's loop its share of the cores
            ray.init(num_cpus=workers, include_dashboard=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        fn = ray.put(run_fn)  # pickled once (a module-level function by reference)
        window = max(1, int(ray.cluster_resources().get("CPU", workers)))
        queue = list(specs)
        pending: dict[Any, S] = {}
        while queue or pending:
            while queue and len(pending) < window:
                spec = queue.pop(0)
                verdict = gate(spec)
                if verdict is not None:
                    yield spec, verdict
                else:
                    pending[remote.remote(fn, spec)] = spec
            if not pending:
                continue
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    yield spec, ray.get(ref)
                except Exception:
                    yield spec, _Failure(traceback.format_exc())
    finally:
        if owned:
            ray.shutdown()


def _bar(total: int, done: int, enabled: bool) -> Any:
    """A rich progress bar (or a no-op one) with `advance(description)`."""

    class _NoBar:
        def __enter__(self) -> _NoBar:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

        def advance(self, description: str) -> None:
            return None

    if not enabled:
        return _NoBar()
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    class _RichBar(_NoBar):
        def __init__(self) -> None:
            self.progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total} runs"),
                TimeElapsedColumn(),
            )
            self.task = self.progress.add_task("sweep", total=total, completed=done)

        def __enter__(self) -> _RichBar:
            self.progress.start()
            return self

        def __exit__(self, *exc: object) -> None:
            self.progress.stop()

        def advance(self, description: str) -> None:
            self.progress.update(self.task, advance=1, description=description)

    return _RichBar()


def _check_sweep(specs: Sequence[Spec], workers: int) -> None:
    """ConfigError for bad `workers` or a duplicate or unsafe key."""
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    seen: set[str] = set()
    for spec in specs:
        key = check_key(spec.key())
        if key in seen:
            raise ConfigError(f"two runs of the sweep share the key {key!r}")
        seen.add(key)


def run_sweep(
    specs: Sequence[S],
    run_fn: Callable[[S], Result],
    store: ResultStore,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    on_result: Callable[[S, Result], None] | None = None,
    label: Callable[[S, Result], str] | None = None,
    report: Callable[[str], None] | None = None,
    poll_s: float = 2.0,
) -> dict[str, Result]:
    """Run the specs whose results `store` lacks; returns every stored result of `specs` by key
    (a run whose stored record is of a newer version is skipped, reported, and left out).

    Args:
        specs: the runs, in the order they go out; keys must be unique.
        run_fn: does one run; a module-level function when it goes to Ray (it is pickled).
        store: where results are read (resume) and written, one as soon as it arrives.
        workers: 1 runs in this process; more runs Ray tasks on a local cluster of that many CPUs.
        ray_address: join this Ray cluster instead (then `workers` is not used).
        progress: show a rich progress bar (finished runs / all runs).
        on_result: called after each new result is stored (e.g. to rewrite a summary table).
        label: the bar's description after a result (default: its key).
        report: where messages go (a corrupt or stale stored result, a failed run, a run
            another sweep holds or finished); default: rich's stderr console.
        poll_s: how often a run locked by another sweep is looked at while this one waits.

    Raises:
        ConfigError: bad `workers`, a duplicate or unsafe key, an identity that is not
            JSON-able (all before any run).
        DependencyError: Ray is needed and missing.
        SweepError: after the sweep, if some runs failed (the others are stored). A run whose
            result cannot be stored (not JSON-able, a failed write) is one of them.
    """
    _check_sweep(specs, workers)
    if report is None:
        from rich.console import Console

        console = Console(stderr=True)

        def report(msg: str) -> None:
            console.print(msg, markup=False, highlight=False)

    results: dict[str, Result] = {}
    todo: list[S] = []
    for spec in specs:
        found = store.lookup(spec)
        if found.result is not None:
            results[spec.key()] = found.result
            continue
        if found.status == "newer":
            report(f"skipping {spec.key()}: {found.reason}; the newer record is kept")
            continue
        if found.status == "partial":
            report(f"completing {spec.key()}: {found.reason}")
        elif found.status != "missing":
            report(f"recomputing {spec.key()}: {found.reason}")
        todo.append(spec)
    if not todo:
        return results
    held: dict[str, RunLock] = {}
    busy: dict[str, str] = {}  # key -> who holds it, reported once

    def gate(spec: S) -> _Failure | _Busy | _Reused | _Newer | None:
        key = spec.key()
        try:
            lock = store.lock(key)
        except OSError as exc:
            return _Failure(f"run {key}: its lock {store.lock_path(key)} cannot be taken: {exc}")
        if isinstance(lock, str):
            return _Busy(lock)
        found = store.lookup(spec)  # again: another sweep may have finished it meanwhile
        if found.result is not None or found.status == "newer":
            lock.release()
            return _Reused(found.result) if found.result is not None else _Newer(found.reason)
        held[key] = lock
        return None

    failures: dict[str, str] = {}
    try:
        with _bar(len(specs), len(results), progress) as bar:
            while todo:
                if workers == 1 and ray_address is None:
                    runs = _run_local(todo, run_fn, gate)
                else:
                    runs = _run_ray(todo, run_fn, workers, ray_address, gate)
                waiting: list[S] = []
                with closing(runs):
                    for spec, res in runs:
                        key = spec.key()
                        if isinstance(res, _Busy):
                            if busy.get(key) != res.who:
                                report(f"{key}: another sweep runs it ({res.who}); waiting for it")
                                busy[key] = res.who
                            waiting.append(spec)
                            continue
                        if isinstance(res, _Newer):
                            report(f"skipping {key}: {res.reason}; the newer record is kept")
                            bar.advance(f"{key}: kept newer")
                            continue
                        if isinstance(res, _Reused):
                            report(f"reusing {key}: another sweep finished it meanwhile")
                            record = res.record
                        elif not isinstance(res, _Failure):
                            try:
                                record = store.save(spec, res)
                            except NewerRecordError as exc:  # written meanwhile by newer code
                                report(f"skipping {key}: {exc}; the newer record is kept")
                                bar.advance(f"{key}: kept newer")
                                continue
                            except Exception as exc:  # not JSON-able, a full disk: it failed
                                res = _Failure(f"run {key}: its result cannot be stored: {exc}")
                            finally:
                                if key in held:
                                    held.pop(key).release()
                        if isinstance(res, _Failure):
                            if key in held:
                                held.pop(key).release()
                            failures[key] = res.text
                            report(f"run {key} failed:\n{res.text}")
                            bar.advance(f"{key}: failed")
                            continue
                        results[key] = record
                        if on_result is not None:
                            on_result(spec, record)
                        bar.advance(label(spec, record) if label is not None else key)
                todo = waiting
                if todo:
                    time.sleep(poll_s)
    finally:
        for lock in held.values():
            lock.release()
    if failures:
        raise SweepError(failures, len(specs))
    return {spec.key(): results[spec.key()] for spec in specs if spec.key() in results}


@dataclass(frozen=True, slots=True)
class Standing:
    """Where a study's requested runs stand, for its report.

    Attributes:
        keys: the requested runs' keys, in the study's order.
        results: the stored results by key (those of `keys` that finished).
        failures: the error text by key of the runs that failed in this sweep.
    """

    keys: tuple[str, ...]
    results: dict[str, Result]
    failures: dict[str, str]

    @property
    def missing(self) -> list[str]:
        """The requested runs without a stored result, in order."""
        return [k for k in self.keys if k not in self.results]

    @property
    def failed(self) -> dict[str, str]:
        """The error of each run that failed and has no stored result."""
        return {k: self.failures[k] for k in self.missing if k in self.failures}

    @property
    def not_run(self) -> list[str]:
        """The requested runs neither stored nor failed (not run yet)."""
        return [k for k in self.missing if k not in self.failures]

    def missing_lines(self) -> list[str]:
        """The report's Markdown section on the runs without a result (none: no lines): one
        bullet each, `failed: <the error's last line>` or `not run yet`."""
        if not self.missing:
            return []
        lines = ["## Runs without a result", ""]
        for key in self.missing:
            err = self.failures.get(key)
            last = err.strip().splitlines()[-1] if err and err.strip() else ""
            lines.append(f"- {key}: " + (f"failed: {last}" if err is not None else "not run yet"))
        lines.append("")
        return lines

    def missing_doc(self) -> dict[str, Any]:
        """The report's JSON fields on the runs: total, finished, failed (key -> error) and
        not run (keys)."""
        return {
            "total_runs": len(self.keys),
            "finished_runs": sum(1 for k in self.keys if k in self.results),
            "failed": self.failed,
            "not_run": self.not_run,
        }


def command_lines(command: str, what: str = "the study") -> list[str]:
    """The Markdown block that ends every study's report: the command that made it, which
    re-run completes or resumes `what` (finished runs are skipped)."""
    return [
        f"Command (re-run it to complete or resume {what}; finished runs are skipped):",
        "",
        "```sh",
        command or "(not recorded)",
        "```",
        "",
    ]


class Study(Protocol[S_contra]):
    """A study on the sweep engine, as `run_study` drives it: every study is one of these, and
    `run_study` is the one way to run it."""

    def prepare(self, specs: Sequence[S_contra]) -> None:
        """Check what the runs need beyond their specs (a data set on disk, an unknown name)
        before anything runs or is written, and raise to refuse the study; called once, first."""
        ...

    def store(self) -> ResultStore:
        """Where the study's run records are read (resume) and written."""
        ...

    def run_fn(self) -> Callable[[S_contra], Result]:
        """The function that does one run: a module-level function, or a `functools.partial`
        of one (it is pickled to Ray)."""
        ...

    def label(self, spec: S_contra, record: Result) -> str:
        """The progress bar's tag after the run of `spec` stored `record`."""
        ...

    def write_report(self, standing: Standing) -> None:
        """Rewrite the study's report from where its runs stand."""
        ...


def run_study(
    study: Study[S],
    specs: Sequence[S],
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    report: Callable[[str], None] | None = None,
) -> dict[str, Result]:
    """Run `specs` of `study` on the engine (`run_sweep`, whose arguments these are), with its
    report written before any run, after every new result, and, when some runs failed, once
    more with their errors before `SweepError` is raised. Returns every stored result by key.
    ConfigError (bad `workers`, a duplicate or unsafe key), and whatever `study.prepare`
    refuses, before the first report."""
    _check_sweep(specs, workers)
    study.prepare(specs)
    keys = tuple(s.key() for s in specs)
    store = study.store()
    results = store.finished(specs)
    study.write_report(Standing(keys, dict(results), {}))

    def done(spec: S, record: Result) -> None:
        results[spec.key()] = record
        study.write_report(Standing(keys, dict(results), {}))

    try:
        return run_sweep(
            specs, study.run_fn(), store, workers=workers, ray_address=ray_address,
            progress=progress, on_result=done, label=study.label, report=report,
        )  # fmt: skip
    except SweepError as exc:
        study.write_report(Standing(keys, dict(results), exc.failures))
        raise


__all__ = [
    "Lookup",
    "NewerRecordError",
    "ResultStore",
    "Spec",
    "Standing",
    "Study",
    "SweepError",
    "check_key",
    "command_lines",
    "run_study",
    "run_sweep",
]
