"""ARTE over a recorded bag (ROS1 or ROS2): `arte bag process`.

The messages go through `arte.io.feed.MessageFeeder`, the same code as the live node, so a
bag processed here and the same bag played into the node give the same cycles and costmap.
Writes into the output folder:

- `dataset.npz`: every self-supervised sample (patch (P, 3, N, N) float32, C_r, stamp, x, y,
  yaw, speed, known fraction);
- `costmaps/costmap_<stamp>.npz` and `.png` every `snapshot_every_s` of bag time and at the
  end (the costmap file format of `arte.core.costmap`: cost, uncertainty,
  lethal, unknown, grid; and the stamp);
- `state.pt`: the learned state (`Arte.save`, map included), to resume or to run the node from;
- `summary.json`: `status` ("running" while it runs, then "complete" or "partial"), `reason`
  (why a partial run stopped), `damage` (where a damaged bag broke, how to repair it),
  messages, cycles, samples, learning steps, `drops` (everything dropped or out of the
  ordinary, by stage: bag reading, message conversion, stream assembly, the loop, the
  sample windows), collapsed `warnings`, stage timings, `segments` and `clock_jumps` (where
  the bag's clock jumped: the segments were run one after another). Strict JSON.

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
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.costmap import Costmap, write_costmaps
from arte.core.errors import ArteError, InputError
from arte.core.io import atomic_write_bytes
from arte.core.types import Pose
from arte.io.bags import (
    BagError,
    BagMessage,
    ClockSegments,
    ReadReport,
    bag_info,
    clock_segments,
    iter_file_order,
    iter_messages,
)
from arte.io.feed import MessageFeeder, Topics
from arte.io.rerun_log import RerunLog
from arte.io.salvage import BagDamage
from arte.io.stream import Cycle, PoseGate, StreamConfig
from arte.pipeline import Arte, ArteConfig, CycleResult, OfflineModel, configure_threads
from arte.pipeline.methods import method as method_of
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


@dataclass(slots=True)
class BagRun:
    """What `process_bag` did (summary.json holds `summary()`)."""

    bag: str
    topics: Topics
    method: str
    messages: Counter[str] = field(default_factory=Counter)
    cycles: int = 0
    events: dict[str, int] = field(default_factory=dict)
    samples: list[Sample] = field(default_factory=list)
    trajectory: list[Pose] = field(default_factory=list)
    snapshots: list[float] = field(default_factory=list)
    final_costmap: Costmap | None = None
    wall_s: float = 0.0
    arte: Arte | None = None
    status: str = "running"
    """"running", "complete" (the bag read to its end) or "partial" (stopped early)."""
    reason: str | None = None
    """Why a partial run stopped (the damage, the error, the signal)."""
    damage: BagDamage | None = None
    salvaged: bool = False
    """The bag's index was unusable: it was read record by record, in file order."""
    read_errors: Counter[str] = field(default_factory=Counter)
    feeder: MessageFeeder | None = None
    warnings: dict[str, int] = field(default_factory=dict)
    """Warning lines by their template, as `collapsed_warnings` counted them."""
    segments: ClockSegments | None = None
    """Where the bag's clock jumped (file order); None: not scanned (a split rosbag2 folder)."""

    def drops(self) -> dict[str, dict[str, int]]:
        """Everything dropped or out of the ordinary, by stage, nonzero counts only:
        "bag" (undecodable messages), "messages" (conversion: malformed clouds, bad poses),
        "stream" (the assembler: gaps, clock jumps, late, overflow, scans without odometry or
        IMU), "loop" (`Arte`: resets, poses out of range, IMU off the clock, unplaced
        scans), "windows" (the sample generator's dropped windows and stream faults)."""
        out: dict[str, dict[str, int]] = {}
        out["bag"] = dict(self.read_errors)
        if self.segments is not None and self.segments.glitches:
            out["bag"]["log_time_glitch"] = self.segments.glitches
        if self.feeder is not None:
            out["messages"] = dict(self.feeder.dropped)
            out["stream"] = dict(self.feeder.assembler.counts)
        a = self.arte
        if a is not None:
            loop: dict[str, int] = {f"reset_{k}": v for k, v in a.time_resets.items()}
            loop.update(a.dropped)
            loop["scans_unplaced"] = a.scans_unplaced
            out["loop"] = loop
            stats = a.generator.stats
            out["windows"] = {
                k: v for k, v in stats.items() if k.startswith(("drop_", "late_", "duplicate_"))
            }
        return {
            k: {n: int(c) for n, c in v.items() if c} for k, v in out.items() if any(v.values())
        }

    def top_drops(self, n: int = 3) -> list[tuple[str, int]]:
        """The `n` biggest drops as ("stage:reason", count), biggest first (idle cycles, which
        are not losses, left out)."""
        flat = [
            (f"{stage}:{k}", v)
            for stage, d in self.drops().items()
            for k, v in d.items()
            if k != "idle_cycle"
        ]
        return sorted(flat, key=lambda kv: (-kv[1], kv[0]))[:n]

    def no_samples_reason(self) -> str:
        """One line: why no sample was made (the biggest drops)."""
        a = self.arte
        if a is not None and a.scans == 0:
            why = "no scan was placed in the map"
        elif not self.cycles:
            why = "no cycle ran"
        else:
            why = "every sample window was dropped"
        top = ", ".join(f"{k} {v:,}" for k, v in self.top_drops())
        return f"0 samples: {why}" + (f"; biggest drops: {top}" if top else "")

    def summary(self) -> dict[str, Any]:
        a = self.arte
        if a is None:
            raise InputError("the run has no ARTE loop to summarise")
        span = (
            (self.trajectory[-1].stamp_s - self.trajectory[0].stamp_s) if self.trajectory else 0.0
        )
        return {
            "bag": self.bag,
            "status": self.status,
            "reason": self.reason,
            "damage": self.damage.to_dict() if self.damage is not None else None,
            "salvaged": self.salvaged,
            "topics": {
                "points": self.topics.points,
                "imu": self.topics.imu,
                "odom": self.topics.odom,
            },
            "method": self.method,
            "messages": dict(self.messages),
            "cycles": self.cycles,
            "scans": a.scans,
            "scans_unplaced": a.scans_unplaced,
            "samples": a.samples_seen,
            "learning_steps": a.step_count,
            "time_resets": dict(a.time_resets),
            "dropped_in_loop": dict(a.dropped),
            "events": self.events,
            "drops": self.drops(),
            "warnings": dict(self.warnings),
            "odometry_span_s": span,
            "wall_s": self.wall_s,
            "cycle_ms": {  # None (JSON null) before any cycle ran
                "p50": a.stage_percentiles(50.0).get("cycle"),
                "p95": a.stage_percentiles(95.0).get("cycle"),
            },
            "snapshots": [round(t, 3) for t in self.snapshots],
            "segments": self.segments.count if self.segments is not None else 1,
            "clock_jumps": [
                {
                    "segment": j.segment,
                    "at_message": j.message,
                    "from_s": j.from_ns / 1e9,
                    "to_s": j.to_ns / 1e9,
                    "step_s": j.step_s,
                }
                for j in (self.segments.jumps if self.segments is not None else ())
            ],
        }


OnCycle = Callable[[Cycle, CycleResult, Arte], object]
"""Called after each cycle with the cycle, what `Arte.process` did, and the loop."""


def run_cycles(arte: Arte, cycles: list[Cycle], run: BagRun, on_cycle: OnCycle | None) -> None:
    """`Arte.process` on each cycle, recording the new samples and the trajectory."""
    for c in cycles:
        before = arte.samples_seen
        res = arte.process(c.poses, c.imu, c.scan, c.extrinsic)
        run.cycles += 1
        if c.poses:
            run.trajectory.append(c.poses[-1])
        if arte.samples_seen > before:
            run.samples.extend(arte.recent_samples(arte.samples_seen - before))
        if on_cycle is not None:
            on_cycle(c, res, arte)


class BagProcessor:
    """ARTE over one bag, step by step, so that whatever stops it the caller still holds the
    run (`self.run`) to save: `__init__` checks the bag and its topics (BagError naming the
    topics it has), finds where its clock jumped and builds the loop; `process()` reads the bag
    to its end or to its damage.

    Clock segments: a bag whose log time jumps (back by more than `salvage.CLOCK_BACK_S`, or
    forward by more than `stream.max_clock_jump_s`, in file order: a stepped clock, two
    recordings in one bag) is run segment by segment, each in file order, with the stream and
    the loop reset once between them (`Arte.new_segment`). Read by log time, two overlapping
    segments interleave, and the loop saw a pose jump at nearly every pose. A bag without a
    jump is read by log time, as rosbags orders it.

    Odometry poses go through a `PoseGate` with the loop's motion bound: an outlier is
    dropped ("odom_outlier"), a relocalisation followed after `RELOCALISE_AFTER` poses.

    On any exception inside `process()` (KeyboardInterrupt included) the run is marked
    "partial" with the reason, its counts and final costmap are filled in, and the exception
    goes on."""

    def __init__(
        self,
        path: str | Path,
        topics: Topics | None = None,
        config: ArteConfig | None = None,
        offline: OfflineModel | None = None,
        base_frame: str = "base_link",
        stream: StreamConfig | None = None,
        snapshot_every_s: float = 10.0,
        progress: Callable[[int, int], None] | None = None,
        on_cycle: OnCycle | None = None,
        on_snapshot: Callable[[BagRun, float, Costmap], object] | None = None,
    ) -> None:
        self.path = path
        self.topics = topics = topics or Topics()
        config = config or ArteConfig()
        info = bag_info(path)
        present = info.topics
        for kind in ("points", "imu", "odom"):
            name = getattr(topics, kind)
            if name not in present:
                listing = ", ".join(f"{t.topic} ({t.msgtype})" for t in present.values())
                where = f" (read up to its damage: {info.damage.where()})" if info.damage else ""
                raise BagError(
                    f"{path}: no topic {name!r} for --{kind}; the bag has{where}: "
                    f"{listing or 'no messages'}"
                )
        self.by_topic = topics.by_topic()
        self.wanted = [t for t in self.by_topic if t in present]
        self.total = sum(present[t].count for t in self.wanted)
        stream = stream or StreamConfig()
        configure_threads(config)
        arte = Arte(config, offline if method_of(config.method).needs_offline else None)
        self.feeder = MessageFeeder(base_frame, stream, gate=pose_gate(config))
        self.segments = clock_segments(
            path,
            [t for t in self.wanted if t != topics.tf_static],
            stream.max_clock_jump_s,
            steady=[topics.tf_static],
        )
        self.run = BagRun(str(path), topics, config.method, arte=arte, feeder=self.feeder)
        self.run.segments = self.segments
        self.snapshot_every_s = snapshot_every_s
        self.progress = progress
        self.on_cycle = on_cycle
        self.on_snapshot = on_snapshot
        self._snapshot_done_at: float | None = None

    def _snapshot(self, stamp_s: float) -> None:
        arte = self.run.arte
        assert arte is not None
        if arte.costmap is None:
            return
        self.run.snapshots.append(stamp_s)
        self._snapshot_done_at = stamp_s
        if self.on_snapshot is not None:
            self.on_snapshot(self.run, stamp_s, arte.costmap)

    def process(self) -> BagRun:
        """Read the bag and run the loop (see the class docstring)."""
        run, arte, feeder = self.run, self.run.arte, self.feeder
        assert arte is not None
        next_snapshot: float | None = None
        t0 = time.perf_counter()
        report = ReadReport()
        done = 0
        try:
            for done, m in enumerate(self._messages(report), start=1):
                if m is None:  # a new clock segment: what is pending runs, then all restarts
                    run_cycles(arte, feeder.flush(), run, self.on_cycle)
                    feeder.restart()
                    arte.new_segment()
                    next_snapshot = None
                    continue
                kind = self.by_topic[m.topic]
                run.messages[kind] += 1
                feeder.feed(kind, m.msg)
                cycles = feeder.cycles()
                if cycles:
                    run_cycles(arte, cycles, run, self.on_cycle)
                    end = cycles[-1].end_s
                    every = self.snapshot_every_s
                    if next_snapshot is None or end < next_snapshot - every:  # start, reset
                        next_snapshot = end + every
                    elif end >= next_snapshot and arte.costmap is not None:
                        self._snapshot(end)
                        next_snapshot = end + every
                if self.progress is not None and done % 200 == 0:
                    self.progress(done, self.total)
            run_cycles(arte, feeder.flush(), run, self.on_cycle)
            run.damage, run.salvaged = report.damage, report.salvaged
            if report.damage is not None:
                run.status = "partial"
                run.reason = f"the bag is damaged: {report.damage.describe()}"
            else:
                run.status = "complete"
            self._finish(t0)
            if self.progress is not None:
                self.progress(self.total, self.total)
        except BaseException as exc:
            run.status = "partial"
            run.damage, run.salvaged = report.damage, report.salvaged
            run.reason = stop_reason(exc, done)
            with contextlib.suppress(Exception):  # the first failure is the one to report
                self._finish(t0)
            raise
        return run

    def _messages(self, report: ReadReport) -> Iterator[BagMessage | None]:
        """The bag's messages: by log time, or, when its clock jumped, segment after segment
        in file order with None between two."""
        run, seg = self.run, self.segments
        if seg is None or seg.count == 1:
            yield from iter_messages(self.path, self.wanted, counter=run.read_errors, report=report)
            return
        of = seg.segment_of
        for k in range(seg.count):
            if k:
                yield None
            yield from iter_file_order(
                self.path,
                self.wanted,
                keep=lambda i, k=k: i < len(of) and of[i] == k,  # type: ignore[misc]
                counter=run.read_errors,
                report=report,
            )

    def _finish(self, t0: float) -> None:
        run, arte = self.run, self.run.arte
        assert arte is not None
        run.final_costmap = arte.costmap
        if arte.costmap is not None:
            end = run.trajectory[-1].stamp_s if run.trajectory else 0.0
            if self._snapshot_done_at != end:
                self._snapshot(end)
        run.wall_s = time.perf_counter() - t0
        run.events = {
            **self.feeder.events(),
            **{f"read_{k}": v for k, v in run.read_errors.items()},
        }


def pose_gate(config: ArteConfig) -> PoseGate:
    """The odometry gate of a run: the loop's motion bound (`max_pose_jump_m` +
    `max_speed_mps` * dt, within `max_clock_jump_s`), see `PoseGate`."""
    return PoseGate(config.max_speed_mps, config.max_pose_jump_m, config.max_clock_jump_s)


def stop_reason(exc: BaseException, message_index: int) -> str:
    """One line: what stopped a run, at which message."""
    if isinstance(exc, KeyboardInterrupt):
        what = str(exc) or "SIGINT"
        return f"interrupted ({what}) at message {message_index:,}"
    first = (str(exc).strip().splitlines() or [""])[0]
    return f"{type(exc).__name__} at message {message_index:,}: {first}"


def process_bag(
    path: str | Path,
    topics: Topics | None = None,
    config: ArteConfig | None = None,
    offline: OfflineModel | None = None,
    base_frame: str = "base_link",
    stream: StreamConfig | None = None,
    snapshot_every_s: float = 10.0,
    progress: Callable[[int, int], None] | None = None,
    on_cycle: OnCycle | None = None,
    on_snapshot: Callable[[BagRun, float, Costmap], object] | None = None,
) -> BagRun:
    """Run ARTE over the bag at `path` (see the module docstring); `on_snapshot(run, stamp,
    costmap)` gets the costmap every `snapshot_every_s` of bag time and at the end (written at
    once: an hour-long bag's snapshots are not held). BagError if a topic is missing (the
    message lists the bag's topics). A damaged bag is read up to its damage (`run.damage`,
    status "partial")."""
    return BagProcessor(
        path, topics, config, offline, base_frame, stream, snapshot_every_s, progress,
        on_cycle, on_snapshot,
    ).process()  # fmt: skip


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
    from arte.experiments.figures import costmap_figure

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


def rerun_logger(log: RerunLog) -> OnCycle:
    """An `on_cycle` that logs each cycle to `log` (`RerunLog.cycle`)."""

    def on_cycle(c: Cycle, res: CycleResult, arte: Arte) -> None:
        scan = arte.last_scan_map if c.scan is not None else None
        cm = arte.costmap if res.costmap_updated else None
        log.cycle(c.end_s, c.poses[-1] if c.poses else None, scan, cm)

    return on_cycle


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
    on_cycle: OnCycle | None = None,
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
        on_cycle, snapshot_writer(out),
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
