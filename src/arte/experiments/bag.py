"""ARTE over a recorded bag (ROS1 or ROS2): `arte bag process`.

The messages go through `arte.io.feed.MessageFeeder`, the same code as the live node, so a
bag processed here and the same bag played into the node give the same cycles and costmap.
Writes into the output folder:

- `dataset.npz`: every self-supervised sample (patch (P, 3, N, N) float32, C_r, stamp, x, y,
  yaw, speed, known fraction);
- `costmaps/costmap_<stamp>.npz` and `.png` every `snapshot_every_s` of bag time and at the
  end (cost, uncertainty, lethal, unknown, origin, resolution);
- `state.pt`: the learned state (`Arte.save`, map included), to resume or to run the node from;
- `summary.json`: messages, cycles, samples, learning steps, everything dropped or out of the
  ordinary (gaps, clock resets, dropped messages), stage timings.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.io import atomic_write_bytes
from arte.core.types import Pose
from arte.io.bags import BagError, bag_info, iter_messages
from arte.io.feed import MessageFeeder, Topics
from arte.io.rerun_log import RerunLog
from arte.io.stream import Cycle, StreamConfig
from arte.pipeline import Arte, ArteConfig, CycleResult, OfflineModel, configure_threads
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

    def summary(self) -> dict[str, Any]:
        a = self.arte
        assert a is not None
        span = (
            (self.trajectory[-1].stamp_s - self.trajectory[0].stamp_s) if self.trajectory else 0.0
        )
        return {
            "bag": self.bag,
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
            "odometry_span_s": span,
            "wall_s": self.wall_s,
            "cycle_ms": {
                "p50": a.stage_percentiles(50.0).get("cycle", float("nan")),
                "p95": a.stage_percentiles(95.0).get("cycle", float("nan")),
            },
            "snapshots": [round(t, 3) for t in self.snapshots],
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
    message lists the bag's topics)."""
    topics = topics or Topics()
    config = config or ArteConfig()
    info = bag_info(path)
    present = info.topics
    for kind in ("points", "imu", "odom"):
        name = getattr(topics, kind)
        if name not in present:
            listing = ", ".join(f"{t.topic} ({t.msgtype})" for t in present.values())
            raise BagError(f"{path}: no topic {name!r} for --{kind}; the bag has: {listing}")
    by_topic = topics.by_topic()
    wanted = [t for t in by_topic if t in present]
    total = sum(present[t].count for t in wanted)
    configure_threads(config)
    arte = Arte(config, offline if config.method != "mean" else None)
    feeder = MessageFeeder(base_frame, stream or StreamConfig())
    run = BagRun(str(path), topics, config.method, arte=arte)
    next_snapshot: float | None = None
    t0 = time.perf_counter()
    read_errors: Counter[str] = Counter()
    for done, m in enumerate(iter_messages(path, wanted, counter=read_errors), start=1):
        kind = by_topic[m.topic]
        run.messages[kind] += 1
        feeder.feed(kind, m.msg)
        cycles = feeder.cycles()
        if cycles:
            run_cycles(arte, cycles, run, on_cycle)
            end = cycles[-1].end_s
            if next_snapshot is None or end < next_snapshot - snapshot_every_s:  # start, reset
                next_snapshot = end + snapshot_every_s
            elif end >= next_snapshot and arte.costmap is not None:
                run.snapshots.append(end)
                if on_snapshot is not None:
                    on_snapshot(run, end, arte.costmap)
                next_snapshot = end + snapshot_every_s
        if progress is not None and done % 200 == 0:
            progress(done, total)
    run_cycles(arte, feeder.flush(), run, on_cycle)
    run.final_costmap = arte.costmap
    if arte.costmap is not None:
        end = run.trajectory[-1].stamp_s if run.trajectory else 0.0
        run.snapshots.append(end)
        if on_snapshot is not None:
            on_snapshot(run, end, arte.costmap)
    if progress is not None:
        progress(total, total)
    run.wall_s = time.perf_counter() - t0
    run.events = {**feeder.events(), **{f"read_{k}": v for k, v in read_errors.items()}}
    return run


def write_dataset(samples: list[Sample], path: Path) -> Path:
    """The self-supervised samples as one npz (see the module docstring)."""
    import io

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
    """One snapshot as npz and PNG."""
    import io

    from arte.experiments.figures import costmap_figure

    name = f"costmap_{stamp_s:010.2f}".replace(".", "_")
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        cost=cm.cost,
        uncertainty=cm.uncertainty,
        lethal=cm.lethal,
        unknown=cm.unknown,
        origin_xy=np.asarray(cm.spec.origin_xy),
        resolution_m=np.asarray(cm.spec.resolution_m),
        stamp_s=np.asarray(stamp_s),
    )
    npz = atomic_write_bytes(folder / f"{name}.npz", buf.getvalue())
    png = costmap_figure(cm, folder / f"{name}.png", f"costmap at {stamp_s:.1f} s", trajectory)
    return [npz, png]


def write_bag_run(run: BagRun, out: Path, command: str = "") -> dict[str, Path]:
    """Write the dataset, the state and the summary into `out` (the snapshots are written
    during the run by `snapshot_writer`)."""
    if run.arte is None:
        raise InputError("the run has no ARTE state to write")
    out.mkdir(parents=True, exist_ok=True)
    paths = {"dataset": write_dataset(run.samples, out / "dataset.npz")}
    paths["state"] = run.arte.save(out / "state.pt", include_map=True)
    summary = run.summary()
    summary["command"] = command
    paths["summary"] = atomic_write_bytes(
        out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode()
    )
    return paths


def snapshot_writer(out: Path) -> Callable[[BagRun, float, Costmap], object]:
    """An `on_snapshot` that writes each costmap into `out/costmaps`, with the trajectory so
    far."""
    folder = out / "costmaps"
    folder.mkdir(parents=True, exist_ok=True)

    def write(run: BagRun, stamp_s: float, cm: Costmap) -> object:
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
