"""`arte bag process`: ARTE over a bag into an output folder (`arte.runners.bag` runs the
loop), and what it writes.

`run_bag` is what `arte bag process` runs: it refuses an `out` that holds an earlier run
(or, `overwrite`, sets it aside once every input is checked and removes it when the new run
has written its summary), writes a "running" summary first, and whatever stops the run (an
error, Ctrl-C, SIGTERM, a damaged bag) still leaves the dataset, the state, the last costmap
and a "partial" summary saying why. Exit codes (`EXIT_*`): 0 complete with samples, 3 no
samples, 4 partial, 130/143 interrupted.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.costmap import Costmap, write_costmaps
from arte.core.errors import ArteError, InputError
from arte.core.io import atomic_write_bytes
from arte.io.feed import Topics
from arte.io.rerun_log import RerunLog
from arte.io.stream import Cycle, StreamConfig
from arte.pipeline import Arte, ArteConfig, CycleResult, OfflineModel
from arte.runners.bag import (
    BagObserver,
    BagProcessor,
    BagRun,
)
from arte.runners.observer import each_cycle
from arte.supervision.generator import Sample

EXIT_OK = 0
EXIT_USAGE = 2
"""Bad arguments, an unreadable bag, an --out holding an earlier run: nothing was done."""
EXIT_NO_SAMPLES = 3
"""The run made no samples (summary.json says why: its biggest drops)."""
EXIT_PARTIAL = 4
"""The run stopped early (a damaged bag, an error): summary.json has status "partial"."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (SIGINT); SIGTERM gives 143. The summary is "partial" and what was done is saved."""

OUTPUTS = ("summary.json", "state.pt", "dataset.npz", "costmaps")
"""What a run writes into its folder (an earlier run is recognised by these)."""


def write_dataset(samples: list[Sample], path: Path) -> Path:
    """The self-supervised samples as one npz (see the module docstring)."""
    if samples:
        patches = np.stack([s.patch for s in samples]).astype(np.float32)
    else:
        patches = np.zeros((0, 3, 0, 0), np.float32)
    fields = {
        name: np.asarray([getattr(s, name) for s in samples], np.float64)
        for name in ("cost", "stamp_s", "x", "y", "yaw_rad", "speed_mps", "known_fraction")
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, patch=patches, **fields)  # type: ignore[arg-type]
    return atomic_write_bytes(path, buf.getvalue())


def write_costmap(
    cm: Costmap, stamp_s: float, folder: Path, trajectory: np.ndarray | None
) -> list[Path]:
    """One snapshot as npz (the costmap file format of `data.costmaps`, at full precision,
    with its `stamp_s`) and PNG."""
    from arte.viz.figures import costmap_figure

    name = f"costmap_{stamp_s:010.2f}".replace(".", "_")
    npz = write_costmaps(
        folder / f"{name}.npz", {"": cm}, precision=np.float32, stamp_s=np.asarray(stamp_s)
    )
    png = costmap_figure(cm, folder / f"{name}.png", f"costmap at {stamp_s:.1f} s", trajectory)
    return [npz, png]


REPLACED = ".replaced-"
"""The prefix of the folder inside --out that holds a replaced run until the new run has
written its summary (`set_aside`)."""


def _earlier_outputs(out: Path) -> list[str]:
    """The names in `out` of an earlier run's files: `OUTPUTS`, atomic_write's temporaries of
    a killed writer, and a run set aside by a run that was killed before it finished."""
    if not out.is_dir():
        return []
    old = sorted(n for n in OUTPUTS if (out / n).exists() or (out / n).is_symlink())
    old += sorted(p.name for n in OUTPUTS for p in out.glob(f".{n}.*.tmp"))
    old += sorted(p.name for p in out.glob(f"{REPLACED}*"))
    return old


def check_out(out: Path, overwrite: bool = False) -> list[str]:
    """Check that a run can write into `out`, changing nothing: InputError (naming it, with the
    fix) when it is not a folder, not writable, or holds an earlier run's outputs and not
    `overwrite`. Returns the earlier run's names (what `set_aside` will move)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    old = _earlier_outputs(out)
    if old and not overwrite:
        raise InputError(
            f"--out {out}: holds an earlier run ({', '.join(old)}); pass --overwrite to "
            "replace it, or choose another folder"
        )
    if out.is_dir():
        try:
            fd, tmp = tempfile.mkstemp(prefix=".arte-write-check.", dir=out)
        except OSError as exc:
            raise InputError(f"--out {out}: not writable ({exc.strerror})") from None
        os.close(fd)
        os.unlink(tmp)
    else:  # created only when the run starts: the nearest folder that exists must be writable
        parent = out.absolute().parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(f"--out {out}: cannot be created in {parent} (not writable)")
    return old


def set_aside(out: Path) -> Path | None:
    """Move an earlier run's outputs (`check_out`'s names) into a new `out/.replaced-<time>-*`
    folder, where they stay until the new run has written its summary (`drop_aside`) or go
    back if it could not (`restore_aside`). None when there was nothing to move. Renames
    within one folder: nothing is copied, nothing is lost if the process dies."""
    old = _earlier_outputs(out)
    if not old:
        return None
    stamp = time.strftime("%Y%m%dT%H%M%S")
    aside = Path(tempfile.mkdtemp(prefix=f"{REPLACED}{stamp}-", dir=out))
    for name in old:
        os.replace(out / name, aside / name)
    return aside


def restore_aside(out: Path, aside: Path) -> None:
    """Put a run set aside back, in place of whatever the new run wrote (its outputs only)."""
    for name in _earlier_outputs(out):
        p = out / name
        if p == aside:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)
    for entry in sorted(aside.iterdir()):
        os.replace(entry, out / entry.name)
    aside.rmdir()


def drop_aside(aside: Path) -> None:
    """Remove a run set aside (the new run has written its summary)."""
    shutil.rmtree(aside, ignore_errors=True)


def strict_json(value: Any) -> Any:
    """`value` with every float that is not finite (NaN, inf) as None: summary.json is strict
    JSON (`allow_nan=False`), which every JSON reader takes; Python's NaN is not JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    if isinstance(value, np.generic):
        return strict_json(value.item())
    return value


def write_summary(run: BagRun, out: Path, command: str = "", **extra: Any) -> Path:
    """summary.json (atomically, strict JSON: a value that is not finite is null)."""
    summary = run.summary()
    summary["command"] = command
    summary.update(extra)
    text = json.dumps(strict_json(summary), indent=2, default=str, allow_nan=False)
    return atomic_write_bytes(out / "summary.json", (text + "\n").encode())


def write_bag_run(run: BagRun, out: Path, command: str = "") -> dict[str, Path]:
    """Write the dataset, the state and then the summary into `out` (the snapshots are
    written during the run by `snapshot_writer`). Each is tried whatever happened to the
    others; the summary names what could not be saved (`save_errors`), and is written last,
    so a summary that says "complete" or "partial" comes with the files it describes."""
    if run.arte is None:
        raise InputError("the run has no ARTE state to write")
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    errors: dict[str, str] = {}
    arte = run.arte
    for name, save in (
        ("dataset", lambda: write_dataset(run.samples, out / "dataset.npz")),
        ("state", lambda: arte.save(out / "state.pt", include_map=True)),
    ):
        try:
            paths[name] = save()
        except Exception as exc:  # save what can be saved; say what could not
            errors[name] = f"{type(exc).__name__}: {exc}"
    paths["summary"] = write_summary(run, out, command, save_errors=errors)
    return paths


def snapshot_writer(out: Path) -> Callable[[BagRun, float, Costmap], object]:
    """An `on_snapshot` that writes each costmap into `out/costmaps`, with the trajectory so
    far."""
    folder = out / "costmaps"

    def write(run: BagRun, stamp_s: float, cm: Costmap) -> object:
        folder.mkdir(parents=True, exist_ok=True)  # at the first snapshot, not before
        traj = np.array([p.position[:2] for p in run.trajectory]) if run.trajectory else None
        return write_costmap(cm, stamp_s, folder, traj)

    return write


def rerun_logger(log: RerunLog) -> BagObserver:
    """An observer that logs each cycle to `log` (`RerunLog.cycle`)."""

    def on_cycle(c: Cycle, res: CycleResult, arte: Arte) -> None:
        scan = arte.last_scan_map if c.scan is not None else None
        cm = arte.costmap if res.costmap_updated else None
        log.cycle(c.end_s, c.poses[-1] if c.poses else None, scan, cm)

    return each_cycle(on_cycle)


class _Collapse(logging.Handler):
    """Writes the first `keep` warnings of each template (the unformatted message) to
    `stream` and counts every one."""

    def __init__(self, keep: int, stream: Any) -> None:
        super().__init__(logging.WARNING)
        self.keep = keep
        self.stream = stream
        self.counts: Counter[str] = Counter()
        self.first: dict[str, str] = {}

    def emit(self, record: logging.LogRecord) -> None:
        key = str(record.msg)
        self.counts[key] += 1
        if key not in self.first:
            with contextlib.suppress(Exception):
                self.first[key] = record.getMessage()
        if self.counts[key] <= self.keep:
            try:
                self.stream.write(record.getMessage() + "\n")
            except Exception:  # a closed stream must not stop the run
                self.handleError(record)


@contextlib.contextmanager
def collapsed_warnings(keep: int = 3, stream: Any = None) -> Iterator[Counter[str]]:
    """ARTE's warnings (loggers "arte", "arte.*") during the block: the first `keep` of each
    kind printed, the rest counted, and at the end one "... N more like: ..." line per kind.
    Yields the counts by template (summary.json's `warnings`)."""
    out = stream if stream is not None else sys.stderr
    logger = logging.getLogger("arte")
    handler = _Collapse(keep, out)
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield handler.counts
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
        for key, n in handler.counts.items():
            if n > keep:
                with contextlib.suppress(Exception):
                    like = handler.first.get(key, key)
                    out.write(f"... and {n - keep:,} more warnings like: {like}\n")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt("SIGTERM") in the block (main thread only), so a
    terminated run unwinds and saves like Ctrl-C."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt("SIGTERM")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def exit_code(run: BagRun, interrupted: BaseException | None = None) -> int:
    """The exit status of a run (see `EXIT_*`)."""
    if isinstance(interrupted, KeyboardInterrupt):
        return 143 if str(interrupted) == "SIGTERM" else EXIT_INTERRUPTED
    if run.status != "complete":
        return EXIT_PARTIAL
    if run.arte is None or run.arte.samples_seen == 0:
        return EXIT_NO_SAMPLES
    return EXIT_OK


def run_bag(
    bag: str | Path,
    out: Path,
    topics: Topics | None = None,
    config: ArteConfig | None = None,
    offline: OfflineModel | None = None,
    base_frame: str = "base_link",
    stream: StreamConfig | None = None,
    snapshot_every_s: float = 10.0,
    overwrite: bool = False,
    command: str = "",
    progress: Callable[[int, int], None] | None = None,
    observers: Sequence[BagObserver] = (),
    warnings_to: Any = None,
) -> tuple[BagRun, int, dict[str, Path]]:
    """`arte bag process`: ARTE over `bag` into `out`, saving whatever happens (see the module
    docstring). Returns the run, its exit code and the files written.

    Everything is checked before `out` is touched: `out` itself (`check_out`), the bag, its
    topics and the loop's config (`BagProcessor`); an ArteError there (a missing topic, an
    --out holding an earlier run without `overwrite`) is raised and nothing was done, an
    earlier run left as it was. With `overwrite`, the earlier run is then set aside
    (`set_aside`) and removed once the new run has written its summary (complete or partial);
    if the new run could not write one, the earlier run is put back. An exception that is
    not ARTE's (a bug) is raised after the partial run is saved."""
    out = Path(out)
    check_out(out, overwrite)
    proc = BagProcessor(
        bag, topics, config, offline, base_frame, stream, snapshot_every_s, progress,
        observers, snapshot_writer(out),
    )  # fmt: skip
    run = proc.run
    out.mkdir(parents=True, exist_ok=True)
    aside = set_aside(out) if overwrite else None
    saved = False
    try:
        write_summary(run, out, command)  # "running": a run killed by SIGKILL says so
        stopped: BaseException | None = None
        try:
            with collapsed_warnings(stream=warnings_to) as counts, sigterm_as_interrupt():
                try:
                    proc.process()
                finally:
                    run.warnings = dict(counts)
        except (KeyboardInterrupt, ArteError) as exc:
            stopped = exc
        finally:
            paths = write_bag_run(run, out, command)
            saved = True
    except BaseException:
        if aside is not None and not saved:  # no summary of the new run: the old one back
            restore_aside(out, aside)
            aside = None
        raise
    finally:
        if aside is not None and saved:
            drop_aside(aside)
    return run, exit_code(run, stopped), paths
