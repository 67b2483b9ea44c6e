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

The store keeps one JSON file per run, `<root>/<key>.json`: the result with `version`, `key`
and `spec` (the identity) in front. On resume a stored file counts only if it parses and its
version, key and identity equal the spec's; a corrupt or half-written file (whatever its bytes:
`lookup` never raises on a file's content), one of an older version, or one written for another
identity under the same key (a changed setting), is reported and the run recomputed, never
silently reused; so is a record whose header is right but whose body the study's `check`
refuses (a field missing, a table cut short: a hand edit, a bug), instead of breaking the
report later. A file of a *newer* version (written by newer code sharing the folder) is
never overwritten: the run is skipped, the newer record kept, and the skip reported; it is not
among the results `run_sweep` returns (its format is not this code's).

Where runs go: `workers = 1` and no `ray_address`: in this process, one after another;
`workers > 1`: Ray tasks on a local cluster of `workers` CPUs (one CPU per run); `ray_address`:
Ray tasks on that existing cluster (the results still come back to this process, which writes
them). Ray is optional and imported only then.

Errors: a run that raises, or whose result cannot be stored (not a dict, not JSON-able, a
write that fails), does not stop the sweep. Its error is reported at once, nothing is stored
for it (the next sweep retries it), the other runs go on, and at the end `run_sweep` raises
`SweepError` naming every failed key and its error, after every successful result is stored.
`KeyboardInterrupt` stops the sweep at once (the stored results stay).

Two sweeps on one store (two processes running the same study into the same folder at once)
never compute a run twice: a run goes out only while its sweep holds the run's lock,
`<root>/<key>.lock` (an exclusive `flock` on the file, which names the holder's pid and
host), and the store is looked up again once the lock is held, so a run the other sweep
finished meanwhile is reused. A run locked by another sweep is left to it: this sweep runs
the others, then waits for it and reuses its result (or runs it, if the other sweep stopped
without one). The kernel drops the lock of a process that dies (kill -9, a crash), so a
stale lock file never blocks anything: the next sweep takes it over. A Ray sweep takes the
lock as each run is submitted, and submits as many runs as the cluster has CPUs at a time.

A study on the engine is a `Study`: its store, its run function, a progress tag and a report.
`run_study` is the glue every study shares: it writes the report from what is stored before
any run, rewrites it after each new result, and when some runs failed writes it once more with
their errors before it raises `SweepError`; the report sees where the runs stand as a
`Standing`, whose `missing_lines` and `missing_doc` every study puts in its report, so that
every study reports a failed or not yet run run the same way.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import reprlib
import socket
import time
import traceback
from collections.abc import Callable, Generator, Sequence
from contextlib import closing, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

from arte.core.errors import ArteError, ConfigError, DependencyError
from arte.core.io import atomic_write_text

_SAFE_KEY = re.compile(r"^[A-Za-z0-9._=+-]+$")
_ENVELOPE = ("version", "key", "spec")

Result = dict[str, Any]


@runtime_checkable
class Spec(Protocol):
    """One run of a sweep (see the module docstring)."""

    def key(self) -> str:
        """File-name-safe name of the run, unique in its sweep."""
        ...

    def identity(self) -> dict[str, Any]:
        """JSON-able fields that fully determine the result."""
        ...


S = TypeVar("S", bound=Spec)
S_contra = TypeVar("S_contra", bound=Spec, contravariant=True)


class SweepError(ArteError):
    """Some runs of a sweep failed; `failures` maps their keys to the error text."""

    def __init__(self, failures: dict[str, str], total: int) -> None:
        self.failures = dict(failures)
        lines = [f"{len(failures)} of {total} runs failed (their results are not stored):"]
        for key, err in failures.items():
            last = err.strip().splitlines()[-1] if err.strip() else "?"
            lines.append(f"  {key}: {last}")
        super().__init__("\n".join(lines))


class NewerRecordError(ConfigError):
    """The store holds a record of a newer result version for this key; it is not overwritten."""


def _jsonable(value: Any, what: str) -> Any:
    """`value` as it reads back from JSON (tuples become lists); ConfigError if not JSON-able
    (an object JSON does not know, a circular or too deeply nested structure)."""
    try:
        return json.loads(json.dumps(value, allow_nan=True))
    except (TypeError, ValueError, RecursionError) as exc:
        raise ConfigError(f"{what} is not JSON-able: {exc}") from None


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother = 4, 80, 80


def _short(value: Any) -> str:
    """A bounded repr of a stored value for a message (never raises, whatever its depth)."""
    try:
        return _SHORT.repr(value)
    except Exception:  # a message must not fail on odd content
        return f"<{type(value).__name__}>"


def _newer(stored: Any, version: int) -> bool:
    """Whether the stored `version` field names a version above this store's."""
    return (
        isinstance(stored, int | float)
        and not isinstance(stored, bool)
        and math.isfinite(stored)
        and stored > version
    )


def check_key(key: str) -> str:
    """`key` if it is a safe file name stem; ConfigError naming it otherwise."""
    if not isinstance(key, str) or not _SAFE_KEY.match(key) or key in (".", ".."):
        raise ConfigError(f"run key {key!r} is not a safe file name (letters, digits, ._=+- only)")
    return key


@dataclass(frozen=True, slots=True)
class Lookup:
    """What the store holds for one spec: `status` is 'ok' (then `result`), 'missing',
    'corrupt' (unreadable, half-written, odd content, an older version), 'newer' (a record of
    a newer result version: kept, never overwritten) or 'stale' (a result of another identity
    under this key); `reason` says why it is not 'ok'."""

    status: str
    result: Result | None = None
    reason: str = ""


class RunLock:
    """The lock of one run key, held by this process (`ResultStore.lock`): an exclusive
    `flock` on `<root>/<key>.lock`, which the kernel releases if the process dies. `release`
    removes the file (while still holding it) and drops the lock."""

    def __init__(self, path: Path, fd: int) -> None:
        self.path = path
        self._fd: int | None = fd

    def release(self) -> None:
        """Drop the lock (idempotent)."""
        if self._fd is None:
            return
        with suppress(OSError):
            self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None


def _holder(fd: int) -> str:
    """Who holds a lock file, from its content ('pid 123 on h'), for a message."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        info = json.loads(os.read(fd, 4096).decode("utf-8"))
        return f"pid {int(info['pid'])} on {info['host']}"
    except Exception:  # being written, or odd content: a message must not fail
        return "another process"


class ResultStore:
    """One JSON file per run, `<root>/<key>.json`, written atomically (temporary file with a
    unique name beside it, then rename).

    Args:
        root: the folder of the run files (created on the first write).
        version: the result format's version; a stored file of another version is not reused.
        check: `check(spec, record)` raises (any exception, its text the reason) when a record
            whose version, key and identity are right has a body the study cannot use; such a
            record is 'corrupt': reported and recomputed, never reused.
    """

    def __init__(
        self,
        root: str | Path,
        version: int = 1,
        check: Callable[[Any, Result], None] | None = None,
    ) -> None:
        self.root = Path(root)
        self.version = version
        self.check = check

    def path(self, key: str) -> Path:
        """The file of run `key`."""
        return self.root / f"{check_key(key)}.json"

    def lookup(self, spec: Spec) -> Lookup:
        """What is stored for `spec`. Never raises on a file's content (any bytes, any JSON,
        any depth): what cannot be read as this store's record is reported as 'corrupt'.
        ConfigError only for a bad spec (an unsafe key, an identity that is not JSON-able)."""
        key = spec.key()
        path = self.path(key)
        identity = _jsonable(spec.identity(), f"identity of {key}")
        try:
            if not path.is_file():
                return Lookup("missing")
            return self._check(path, key, identity, spec)
        except Exception as exc:  # odd content must not stop a sweep: report it
            return Lookup("corrupt", reason=f"{path}: not a readable record ({_short(exc)})")

    def _check(self, path: Path, key: str, identity: Any, spec: Spec) -> Lookup:
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
        except RecursionError:
            return Lookup("corrupt", reason=f"{path}: JSON nested too deeply to read")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            return Lookup("corrupt", reason=f"{path}: not readable JSON ({exc})")
        if not isinstance(stored, dict):
            return Lookup("corrupt", reason=f"{path}: not a JSON object")
        version = stored.get("version")
        if _newer(version, self.version):
            return Lookup(
                "newer",
                reason=f"{path}: result version {_short(version)}, newer than this code's "
                f"{self.version}",
            )
        if version != self.version or isinstance(version, bool):
            return Lookup(
                "corrupt",
                reason=f"{path}: result version {_short(version)}, not {self.version}",
            )
        if stored.get("key") != key:
            return Lookup("corrupt", reason=f"{path}: holds key {_short(stored.get('key'))}")
        if stored.get("spec") != identity:
            return Lookup(
                "stale",
                reason=f"{path}: written for {_short(stored.get('spec'))}, the run is now "
                f"{_short(identity)}",
            )
        if self.check is not None:
            try:
                self.check(spec, stored)
            except Exception as exc:  # the study's own check: its text is the reason
                return Lookup("corrupt", reason=f"{path}: a malformed record ({_short(exc)})")
        return Lookup("ok", stored)

    def lock_path(self, key: str) -> Path:
        """The lock file of run `key`."""
        return self.root / f"{check_key(key)}.lock"

    def lock(self, key: str) -> RunLock | str:
        """Take the lock of run `key` without waiting: the held `RunLock`, or, when another
        process holds it, who ('pid 123 on host'). OSError if the lock file cannot be made."""
        path = self.lock_path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                who = _holder(fd)
                os.close(fd)
                return who
            except BaseException:
                os.close(fd)
                raise
            try:  # the file may have been released (removed) between open and flock
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            info = {"pid": os.getpid(), "host": socket.gethostname(), "key": key}
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, json.dumps(info).encode("utf-8"))
            return RunLock(path, fd)

    def load(self, spec: Spec) -> Result | None:
        """The stored result of exactly `spec`, or None."""
        return self.lookup(spec).result

    def save(self, spec: Spec, result: Result) -> Result:
        """Store `result` of `spec`; returns the stored record (`version`, `key`, `spec` first,
        then the result's own fields in their order). A result that carries one of those three
        fields with another value, or is not JSON-able, is refused (ConfigError); a stored
        record of a newer version is never overwritten (NewerRecordError)."""
        key = spec.key()
        if not isinstance(result, dict):
            raise ConfigError(f"run {key}: the run function returned {type(result).__name__}")
        head = {
            "version": self.version,
            "key": key,
            "spec": _jsonable(spec.identity(), f"identity of {key}"),
        }
        for field in _ENVELOPE:
            if field in result and _jsonable(result[field], field) != head[field]:
                raise ConfigError(
                    f"run {key}: its result's {field!r} is {result[field]!r}, "
                    f"the store's is {head[field]!r}"
                )
        record = _jsonable({**head, **result}, f"result of {key}")
        found = self.lookup(spec)
        if found.status == "newer":
            raise NewerRecordError(f"run {key}: not stored, {found.reason}")
        atomic_write_text(self.path(key), json.dumps(record, indent=1))
        return record

    def finished(self, specs: Sequence[Spec]) -> dict[str, Result]:
        """The stored results of `specs`, by key (bad or stale files left out)."""
        out = {}
        for spec in specs:
            res = self.load(spec)
            if res is not None:
                out[spec.key()] = res
        return out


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
        ray.init(num_cpus=workers, include_dashboard=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_fn)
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
                    pending[remote.remote(spec)] = spec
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
        if found.status != "missing":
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
    """A study on the sweep engine, as `run_study` drives it."""

    def store(self) -> ResultStore:
        """Where the study's run records are read (resume) and written."""
        ...

    def run_fn(self) -> Callable[[S_contra], Result]:
        """The function that does one run: a module-level function (it is pickled to Ray)."""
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
    ConfigError (bad `workers`, a duplicate or unsafe key) before the first report."""
    _check_sweep(specs, workers)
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
