"""Output paths checked before any work: a command that would fail to write its result at the
end fails at the start instead, in one line."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from arte.core.errors import InputError

# The folders the checks below created (each that did not exist before), so that a command
# that then fails (a bad option, a missing file) leaves nothing behind: `remove_created()`.
_CREATED: list[Path] = []


def remove_created() -> None:
    """Remove the folders this process's checks created that are still empty, deepest
    first: a command refused after its output folder was checked writes nothing."""
    for folder in sorted(set(_CREATED), key=lambda f: len(f.parts), reverse=True):
        with contextlib.suppress(OSError):
            folder.rmdir()  # only if empty
    _CREATED.clear()


def _probe(folder: Path, what: str) -> None:
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{what} {folder}: exists and is not a folder")
    missing = [f for f in (folder, *folder.parents) if not f.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _CREATED.extend(f.absolute() for f in missing)
    except OSError as exc:
        _CREATED.extend(f.absolute() for f in missing if f.exists())
        raise InputError(f"{what} {folder}: cannot create the folder ({exc.strerror})") from None
    if not folder.is_dir():
        raise InputError(f"{what} {folder}: exists and is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".arte-write-check.", dir=folder)
    except OSError as exc:
        raise InputError(f"{what} {folder}: not writable ({exc.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


def writable_dir(path: Path, what: str = "--out") -> Path:
    """Create `path` if needed and check a file can be written in it; InputError otherwise."""
    _probe(Path(path), what)
    return Path(path)


def writable_file(path: Path, what: str = "--out") -> Path:
    """Check that `path` can be written (its folder created if needed, not itself a folder)."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p}: is a folder, a file name is needed")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"{what} {p}: exists and is not writable")
    _probe(p.parent if str(p.parent) else Path("."), what)
    return p
