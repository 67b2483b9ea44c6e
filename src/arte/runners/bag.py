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

`arte.runners.bag_run.run_bag` is what the command runs (the output folder, the exit codes,
what is saved when a run stops).
"""

from __future__ import annotations

import contextlib
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arte.core.costmap import Costmap
from arte.core.errors import InputError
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
from arte.io.salvage import BagDamage
from arte.io.stream import Cycle, PoseGate, StreamConfig
from arte.pipeline import Arte, ArteConfig, OfflineModel, configure_threads
from arte.pipeline.methods import method as method_of
from arte.runners.observer import Observer
from arte.supervision.generator import Sample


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


BagObserver = Observer[Cycle]
"""An observer of a bag run: its cycles are the stream's (`arte.io.stream.Cycle`)."""


def run_cycles(
    arte: Arte, cycles: list[Cycle], run: BagRun, observers: Sequence[BagObserver] = ()
) -> None:
    """`Arte.process` on each cycle, recording the new samples and the trajectory; each
    observer is told the cycle."""
    for c in cycles:
        before = arte.samples_seen
        res = arte.process(c.poses, c.imu, c.scan, c.extrinsic)
        run.cycles += 1
        if c.poses:
            run.trajectory.append(c.poses[-1])
        if arte.samples_seen > before:
            run.samples.extend(arte.recent_samples(arte.samples_seen - before))
        for observer in observers:
            observer.cycle(c, res, arte)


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
        observers: Sequence[BagObserver] = (),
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
        self.observers = tuple(observers)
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
        for observer in self.observers:
            observer.start(arte)
        try:
            for done, m in enumerate(self._messages(report), start=1):
                if m is None:  # a new clock segment: what is pending runs, then all restarts
                    run_cycles(arte, feeder.flush(), run, self.observers)
                    feeder.restart()
                    arte.new_segment()
                    next_snapshot = None
                    continue
                kind = self.by_topic[m.topic]
                run.messages[kind] += 1
                feeder.feed(kind, m.msg)
                cycles = feeder.cycles()
                if cycles:
                    run_cycles(arte, cycles, run, self.observers)
                    end = cycles[-1].end_s
                    every = self.snapshot_every_s
                    if next_snapshot is None or end < next_snapshot - every:  # start, reset
                        next_snapshot = end + every
                    elif end >= next_snapshot and arte.costmap is not None:
                        self._snapshot(end)
                        next_snapshot = end + every
                if self.progress is not None and done % 200 == 0:
                    self.progress(done, self.total)
            run_cycles(arte, feeder.flush(), run, self.observers)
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
        finally:
            for observer in self.observers:
                observer.end(arte)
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
    observers: Sequence[BagObserver] = (),
    on_snapshot: Callable[[BagRun, float, Costmap], object] | None = None,
) -> BagRun:
    """Run ARTE over the bag at `path` (see the module docstring); every observer is told the
    start, each cycle and the end; `on_snapshot(run, stamp,
    costmap)` gets the costmap every `snapshot_every_s` of bag time and at the end (written at
    once: an hour-long bag's snapshots are not held). BagError if a topic is missing (the
    message lists the bag's topics). A damaged bag is read up to its damage (`run.damage`,
    status "partial")."""
    return BagProcessor(
        path, topics, config, offline, base_frame, stream, snapshot_every_s, progress,
        observers, on_snapshot,
    ).process()  # fmt: skip
