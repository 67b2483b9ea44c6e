"""Atomic file writes (a temporary file in the same folder, fsync, then rename), the one
writer of strict-JSON files (`atomic_write_json`), the one reader of torch files (archive integrity checked, `weights_only`, one-line errors), and the one
envelope of ARTE's torch files (`write_envelope` / `read_envelope`)."""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import sys
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

from arte.core.errors import CheckpointError, InputError, short_repr


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_temps(target: Path) -> int:
    """Remove temporary files of `atomic_write` beside `target` whose writer process is gone (a
    save killed mid-way); returns how many."""
    removed = 0
    for tmp in target.parent.glob(f".{target.name}.*.tmp"):
        parts = tmp.name[len(target.name) + 2 :].split(".")
        if not parts or not parts[0].isdigit():
            continue
        pid = int(parts[0])
        if pid == os.getpid() or _pid_alive(pid):
            continue
        try:
            tmp.unlink()
            removed += 1
        except OSError:
            pass
    return removed


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], None]) -> Path:
    """Call `write(fileobj)` on a temporary file beside `path`, then rename it onto `path`.

    A crash leaves either the old file or the new one, never a half-written file. The temporary
    file's name carries the writer's pid; the next save removes those of writers that died.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(target)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent
    )
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically."""

    def write(fh: BinaryIO) -> None:
        fh.write(data)

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 `text` to `path` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


JSON_MAX_DEPTH = 64
"""Most levels of containers a JSON file ARTE writes may nest (far above any report's)."""

_FLOAT_MAX = int(sys.float_info.max)


def _json_key(key: Any, where: str) -> str:
    """The string `json` writes for a mapping key (`True` -> "true", `1.0` -> "1.0")."""
    if isinstance(key, str):
        return key
    if key is None or isinstance(key, bool | int | float):
        return json.dumps(key)
    raise InputError(f"{where}: a key {short_repr(key)} ({type(key).__name__}) is not a JSON key")


def json_walk(
    value: Any,
    leaf: Callable[[Any, str], Any],
    key: Callable[[Any, str], str] | None = None,
    max_depth: int = JSON_MAX_DEPTH,
    prepare: Callable[[Any], Any] | None = None,
) -> Any:
    """`value` with its containers walked (mappings to dicts of string keys, lists and tuples
    to lists) and every other value replaced by `leaf(value, where)`: the one walk of ARTE's
    JSON writers (`json_text` and the records' codec). `prepare(value)`, when given, comes
    first for every value (the codec's arrays to lists). InputError naming where it lies
    (`$` the root) for nesting deeper than `max_depth`, a cycle, or two keys that write as one
    string (`key`: the string a key writes as; `_json_key`, json's own, by default)."""
    key_of = key or _json_key
    open_: dict[int, str] = {}

    def walk(v: Any, at: str, depth: int) -> Any:
        if prepare is not None:
            v = prepare(v)
        if not isinstance(v, Mapping | list | tuple):
            return leaf(v, at)
        if depth >= max_depth:
            raise InputError(f"{at}: nested deeper than {max_depth} levels")
        if id(v) in open_:
            raise InputError(f"{at} is a cycle: it holds {open_[id(v)]} itself")
        open_[id(v)] = at
        try:
            if isinstance(v, Mapping):
                out: dict[str, Any] = {}
                keys: dict[str, Any] = {}
                for k, item in v.items():
                    name = key_of(k, at)
                    if name in keys:
                        raise InputError(
                            f"{at}: keys {short_repr(keys[name])} and {short_repr(k)} both "
                            f"write as {json.dumps(name)}: one value would be lost"
                        )
                    keys[name] = k
                    out[name] = walk(item, f"{at}.{name}", depth + 1)
                return out
            return [walk(item, f"{at}[{i}]", depth + 1) for i, item in enumerate(v)]
        finally:
            del open_[id(v)]

    return walk(value, "$", 0)


def _strict_leaf(value: Any, where: str, null: bool) -> Any:
    """A value that is not a container, checked for strict JSON (non-finite floats as None if
    `null`); InputError for what has no exact strict-JSON form."""
    if value is None or isinstance(value, str | bool):
        return value
    if isinstance(value, int):
        if abs(value) > _FLOAT_MAX:
            raise InputError(f"{where}: an integer too large for a float ({short_repr(value)})")
        return value
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        if null:
            return None
        raise InputError(
            f"{where}={value!r}: NaN and infinity have no strict-JSON form (a value that may "
            f"be missing is written with nan_as_null=True)"
        )
    article = "an" if type(value).__name__[:1] in "aeiou" else "a"
    raise InputError(f"{where}: {article} {type(value).__name__} is not a JSON value")


def json_text(
    value: Any, *, indent: int | None = 1, nan_as_null: bool = False, what: str = "JSON"
) -> str:
    """`value` as strict JSON text (RFC 8259: `allow_nan=False`), what `json.dumps` writes
    for it otherwise.

    NaN and ±inf have no JSON form (Python's `json` writes `NaN` / `Infinity` by default, which
    no strict reader takes): with `nan_as_null` they are written as `null`, for a writer whose
    numbers may legitimately be missing (a statistic of too few samples, a growth before two
    rows); without it they are an error, a bug of the writer. Also refused, each with one
    InputError naming `what` and where the value lies (`$.rows[3].x`): a value of no JSON
    type (numpy scalars other than float64 included), an integer beyond a float's range,
    nesting deeper than `JSON_MAX_DEPTH`, a cycle, and keys that write as one string."""
    try:
        doc = json_walk(value, lambda v, at: _strict_leaf(v, at, nan_as_null))
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None
    return json.dumps(doc, indent=indent, allow_nan=False)


def atomic_write_json(
    path: str | os.PathLike[str],
    value: Any,
    *,
    indent: int | None = 1,
    nan_as_null: bool = False,
    newline: bool = False,
) -> Path:
    """Write `json_text(value, indent=, nan_as_null=)` (and a final newline if `newline`) to
    `path` atomically: the one writer of ARTE's JSON files. The text is whole before the file
    is touched, so a refused value (InputError naming the file) leaves the old file as it was;
    the studies' records write through `arte.sweep.records` (the same rules, with
    ±inf as strings), which ends here too."""
    text = json_text(value, indent=indent, nan_as_null=nan_as_null, what=str(Path(path)))
    return atomic_write_text(path, text + ("\n" if newline else ""))


def read_torch_file(path: str | os.PathLike[str], what: str) -> Any:
    """Load a file written by `torch.save`, safely: every archive member's CRC is checked first
    (a flipped byte is caught), then `torch.load(weights_only=True)` (no code runs). Any failure
    is one CheckpointError naming the file and `what` it should have been."""
    import torch  # core needs torch only here

    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such {what} file")
    try:
        with zipfile.ZipFile(p) as zf:
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CheckpointError(f"{p}: not a readable {what} (not a torch archive: {exc})") from exc
    except Exception as exc:  # zipfile raises what its decoders raise on garbage
        raise CheckpointError(f"{p}: not a readable {what} ({type(exc).__name__})") from exc
    if bad is not None:
        raise CheckpointError(f"{p}: corrupt {what} (checksum of {bad!r} does not match)")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CheckpointError(f"{p}: not a readable {what} ({first})") from exc
    except Exception as exc:
        raise CheckpointError(f"{p}: not a readable {what} ({type(exc).__name__})") from exc


ENVELOPE_VERSION = 1
"""The `format_version` every ARTE torch file is written with (and the only one read)."""


def write_envelope(
    path: str | os.PathLike[str],
    fmt: str,
    payload: dict[str, Any],
    version: int = ENVELOPE_VERSION,
) -> Path:
    """Write `{"format": fmt, "format_version": version, **payload}` with `torch.save` to
    `path` atomically: the one envelope of the learner checkpoints, the ARTE states and the Off
    models, which tells one kind of file from another and a file from a later version."""
    import torch  # core needs torch only here

    if "format" in payload or "format_version" in payload:
        raise InputError("an envelope's payload may not hold 'format' or 'format_version'")
    buf = io.BytesIO()
    torch.save({"format": fmt, "format_version": version, **payload}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def read_envelope(
    path: str | os.PathLike[str], fmt: str, what: str, version: int = ENVELOPE_VERSION
) -> dict[str, Any]:
    """The payload of `write_envelope`'s file (without "format" and "format_version").

    CheckpointError naming the file if it cannot be read (`read_torch_file`), is not a
    `what` (no format `fmt`), or is of another format version; the payload itself is the
    caller's to check."""
    p = Path(path)
    obj = read_torch_file(p, what)
    if not isinstance(obj, dict) or obj.get("format") != fmt:
        raise CheckpointError(f"{p}: not an {what} (no format {fmt!r})")
    if obj.get("format_version") != version:
        raise CheckpointError(
            f"{p}: {what} format version {obj.get('format_version')!r}, this ARTE reads {version}"
        )
    return {k: v for k, v in obj.items() if k not in ("format", "format_version")}
