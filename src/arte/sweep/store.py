"""The sweep engine's result store: one JSON record per run, looked up, checked and locked.

The store keeps one JSON file per run, `<root>/<key>.json`: the result with `version`, `key`
and `spec` (the identity) in front. On resume a stored file counts only if it parses and its
version, key and identity equal the spec's; a corrupt or half-written file (whatever its bytes:
`lookup` never raises on a file's content), one of an older version, or one written for another
identity under the same key (a changed setting), is reported and the run recomputed, never
silently reused; so is a record whose header is right but whose body the study's `check`
refuses (a field missing, a table cut short: a hand edit, a bug), instead of breaking the
report later. A record the study's `check` finds sound but short of what the spec asks (it raises
`IncompleteRecord`: a method added to the run since) is 'partial': reported as being completed
and run again, and the run function may reuse what it holds (`arte evaluate` keeps a case's
truth and the predictions it has). A file of a *newer* version (written by newer code sharing the folder) is
never overwritten: the run is skipped, the newer record kept, and the skip reported; it is not
among the results `run_sweep` returns (its format is not this code's).

Two sweeps on one store (two processes running the same study into the same folder at once)
never compute a run twice: a run goes out only while its sweep holds the run's lock,
`<root>/<key>.lock` (an exclusive `flock` on the file, which names the holder's pid and
host), and the store is looked up again once the lock is held, so a run the other sweep
finished meanwhile is reused. A run locked by another sweep is left to it: this sweep runs
the others, then waits for it and reuses its result (or runs it, if the other sweep stopped
without one). The kernel drops the lock of a process that dies (kill -9, a crash), so a
stale lock file never blocks anything: the next sweep takes it over. A Ray sweep takes the
lock as each run is submitted, and submits as many runs as the cluster has CPUs at a time.

The engine that runs the specs is `arte.sweep.engine`; the records' JSON codec is
`arte.sweep.records`.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import reprlib
import socket
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

from arte.core.errors import ArteError, ConfigError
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


class IncompleteRecord(Exception):
    """Raised by a store's `check` when a stored record is sound but lacks part of what its
    spec asks (its text says what): the record is 'partial', the run done again to complete
    it."""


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
    a newer result version: kept, never overwritten), 'stale' (a result of another identity
    under this key) or 'partial' (sound, but short of what the spec asks: `IncompleteRecord`);
    `reason` says why it is not 'ok'."""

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
            record is 'corrupt': reported and recomputed, never reused; `IncompleteRecord`
            makes it 'partial': reported and run again to complete it.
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
            except IncompleteRecord as exc:  # sound, but the run asks for more: completed
                return Lookup("partial", reason=f"{path}: {exc}")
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
