"""The ARTE loop (paper Algorithm 1): map, self-supervision, online learning, costmap.

`Arte.process` is fed whatever arrived since the last call (poses, IMU batches, a LiDAR scan)
from any source (the simulator, a bag, a ROS node) and runs one cycle:

1. the map follows the robot and takes the scan (returns from the robot's own body removed);
2. C_n is recomputed and, every `snapshot_spacing_m` of travel, snapshotted for supervision;
3. the sample generator pairs the streams into new {C_n, C_r} samples (B_on);
4. if enough arrived, one learning step: retrieve from memory (MIR for mir/eru), step (ERU loss
   for eru), update the reservoir;
5. the costmap is refreshed from the current C_n, priced by a copy of the model that follows the
   learner's after each step: a step's weights price the costmap from the next cycle on (with
   `parallel_learning` the step runs beside the costmap, on the loop's helper thread).

A loop with two cores or more (`ArteConfig.cores`) runs its independent work on one helper
thread: the ray walk, the evidence's copies and the plane fit beside the map's other kernels,
C_n beside the constraint mask, the learning step beside the costmap. The results are the same
to the bit.

The Off model lives in `pipeline.offline`, the state's format and validation in
`pipeline.state`, the methods in `pipeline.methods`.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import time
from collections import Counter, deque
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from arte.core.costmap import Costmap
from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.core.heap import release_free_heap
from arte.core.poses import PoseBuffer
from arte.core.stats import RunningStats
from arte.core.threads import loop_cores, set_threads, torch_threads
from arte.core.types import FIXED_FRAMES, MAX_COORD_M, ImuBatch, PointCloud, Pose
from arte.costmap.build import mean_costmap, model_costmap
from arte.costmap.incremental import IncrementalCostmap
from arte.learning.learners import OnlineLearner, make_learner
from arte.learning.records import StepStats
from arte.learning.wheelnet import WheelPatchNet
from arte.mapping.gridmap import GridMap
from arte.pipeline.config import ArteConfig
from arte.pipeline.methods import method
from arte.pipeline.offline import (
    OfflineModel,
    check_bins,
    check_model_state,
    make_model,
    predict_cost,
    samples_to_tensors,
)
from arte.pipeline.state import (
    check_state,
    map_to_tensors,
    pending_to_tensors,
    read_state,
    write_state,
)
from arte.supervision.cost import CostBins
from arte.supervision.generator import Sample, SampleGenerator
from arte.supervision.patches import MapSnapshot

STAGES = ("map_insert", "map_layers", "supervision", "learning", "costmap")

log = logging.getLogger("arte")


class CycleResult(NamedTuple):
    """What one `Arte.process` call did.

    Attributes:
        new_samples: samples the generator produced in this cycle.
        step: the learning step's statistics, or None if no step ran.
        costmap_updated: whether the costmap was refreshed.
        timings_ms: wall time of each stage that ran (keys from STAGES) and "cycle".
    """

    new_samples: int
    step: StepStats | None
    costmap_updated: bool
    timings_ms: dict[str, float]


def configure_threads(config: ArteConfig) -> None:
    """Set torch's intra-op threads (`torch_threads`, process-wide) and numba's threads
    (`map_threads`; numba's setting is per calling thread) for the loop. An explicit call (the
    CLI, the experiment runners, and the ROS node's worker thread make it), never a side effect
    of building an `Arte`: a program that embeds ARTE keeps its own settings unless it asks.
    Call it on the thread that runs `Arte.process`: in another thread numba uses every core,
    and its parallel reductions round differently. The costmap's dense pass switches to
    `costmap_threads` and back by itself."""
    set_threads(torch_threads=config.torch_threads, numba_threads=config.map_threads)


def _placeable(p: Pose) -> bool:
    """Whether a map can be centred at `p`: a position within +-MAX_COORD_M and a finite stamp
    (any size: a robot's clock reads about 1.7e9 s since 1970; the loop's clock checks handle
    its jumps)."""
    x, y, z = p.position
    return math.isfinite(p.stamp_s) and all(
        math.isfinite(v) and abs(v) <= MAX_COORD_M for v in (x, y, z)
    )


class Arte:
    """The ARTE loop for one robot (see the module docstring).

    Args:
        config: method and components.
        offline: the Off model (bins + weights); required by every method but `mean`. The
            learning methods start from it, as the paper's FT and ARTE do.
    """

    RECENT_KEPT = 1000
    """Generated samples kept for inspection (`recent_samples`)."""
    POSES_KEPT = 256
    """Odometry poses kept to place scans (about 5 s at 50 Hz)."""
    STEPS_KEPT = 256
    """Latest learning steps kept in `steps` (`step_count` counts them all): 16 minutes of
    steps at the loop's 2.7 samples/s; a ring that takes hours to fill reads as memory growth in
    a soak (docs/arte.md, "Why the loop's defaults")."""
    TIMINGS_KEPT = 1024
    """Latest wall times kept per stage (`timings[stage].recent`); the quantiles cover all."""
    HEAP_TRIM_EVERY = 600
    """Cycles between two `release_free_heap` calls (a minute at 10 Hz; about 1 ms each), so
    the allocator's fragmentation does not grow RSS over hours (`heap_trims` counts them)."""

    def __init__(
        self,
        config: ArteConfig | None = None,
        offline: OfflineModel | None = None,
    ) -> None:
        self.config = config or ArteConfig()
        cfg = self.config
        kind = method(cfg.method)
        if kind.needs_offline and offline is None:
            raise ConfigError(f"method {cfg.method!r} needs the Off model (train_offline)")
        # One robot (ArteConfig.robot): the costmap scores the generator's training footprint.
        self.robot = cfg.robot
        self._costmap_cfg = cfg.costmap
        if offline is not None:
            check_bins(offline.bins, cfg)
            check_model_state(offline.model_state, cfg)
        self.bins: CostBins | None = offline.bins if offline else None
        self.generator = SampleGenerator(cfg.supervision)
        self.map: GridMap | None = None
        self.model: WheelPatchNet | None = None
        self.learner: OnlineLearner | None = None
        if kind.needs_offline:
            assert offline is not None
            self.model = make_model(cfg)
            self.model.load_state_dict(offline.model_state)
            if kind.learner is not None:
                n = cfg.patch_cells
                self.learner = make_learner(
                    kind.learner, self.model, (3, n, n), cfg.num_classes, cfg.ocl, seed=cfg.seed
                )
            else:
                self.model.eval()
        # The costmap's model: a copy of the learner's, brought up to it after each step
        # (`_reprice`), so the step need not wait for the costmap nor the costmap for the step.
        self._pricing: WheelPatchNet | None = None
        if self.learner is not None and self.model is not None:
            self._pricing = copy.deepcopy(self.model).eval()
            self._pricing.requires_grad_(False)
        self.reprices = 0
        """Times the costmap's model was brought up to the learner's."""
        self.cores = cfg.cores or loop_cores()
        """The cores the loop uses (`ArteConfig.cores`; 0 there: its share of the machine)."""
        self.parallel_learning = (
            self.cores >= 2 if cfg.parallel_learning is None else cfg.parallel_learning
        ) and self.learner is not None
        """Whether the learning step runs on the helper thread, beside the costmap."""
        # One helper thread, its numba threads the loop's (numba's count is per thread).
        self._executor: ThreadPoolExecutor | None = (
            ThreadPoolExecutor(
                1,
                thread_name_prefix="arte-help",
                initializer=set_threads,
                initargs=(None, cfg.map_threads),
            )
            if self.cores >= 2 or self.parallel_learning
            else None
        )
        self._map_helper = self._executor if self.cores >= 2 else None
        self._queue: list[Sample] = []
        self._replay_left = 0
        self.replays = 0
        """Optimiser steps on batches of the memory (`replay_steps`)."""
        self._recent: deque[Sample] = deque(maxlen=self.RECENT_KEPT)
        self._pose: Pose | None = None
        self._cn: np.ndarray | None = None
        self._known: np.ndarray | None = None
        self._lethal: np.ndarray | None = None
        self._costmap: Costmap | None = None
        self._dirty = False
        self._costmap_cache = IncrementalCostmap(cfg.costmap)
        self.incremental_costmap = True
        """Recompute the costmap only where its inputs changed since the last pass, and all
        of it after a learning step, a scroll off the costmap's lattice or a settings change
        (`costmap.incremental`); False recomputes every cell every pass, the dense pass over
        every cell of before issue 32 (`model_costmap(sparse=False)`: the reference `arte
        bench cycle` times against). Both give the same costmap (within float rounding)."""
        self.samples_seen = 0
        # Bounded histories: a robot runs this for hours.
        self.steps: deque[StepStats] = deque(maxlen=self.STEPS_KEPT)
        self.step_count = 0
        self.timings: dict[str, RunningStats] = {
            k: RunningStats(keep=self.TIMINGS_KEPT) for k in (*STAGES, "cycle")
        }
        self.scans = 0
        self.self_points = 0
        self.scans_unplaced = 0
        self.last_scan_map: PointCloud | None = None
        self.last_scan_origin: tuple[float, float, float] | None = None
        """The LiDAR's position (odom frame) at the last placed scan: its rays' origin."""
        self._recent_poses = PoseBuffer(keep=self.POSES_KEPT)
        self.time_resets: Counter[str] = Counter()
        """Clock steps ("clock") and pose jumps ("pose") that reset the pairing."""
        self.dropped: Counter[str] = Counter()
        """Inputs dropped before the generator: "imu_off_clock", "pose_out_of_range" (a pose
        beyond +-MAX_COORD_M or not finite: an odometry glitch no map can be placed at)."""
        self.cycles = 0
        self.heap_trims = 0
        """`release_free_heap` calls made (every HEAP_TRIM_EVERY cycles; none without glibc)."""

    # -- the loop ---------------------------------------------------------------------------
    def process(
        self,
        pose: Pose | Sequence[Pose] | None = None,
        imu: ImuBatch | None = None,
        scan: PointCloud | None = None,
        extrinsic: Pose | None = None,
        learn: bool = True,
        refresh_costmap: bool = True,
    ) -> CycleResult:
        """Run one cycle on what arrived since the last call (see the module docstring).

        Everything lives in the odometry frame, as on a robot (odom -> base_link -> lidar):

        Args:
            pose: the latest odometry pose(s) of the base (odom frame), any order.
            imu: IMU samples since the last call (body frame).
            scan: a LiDAR scan in frame "lidar" (placed with the odometry pose at the scan's
                stamp, interpolated, composed with the base -> LiDAR extrinsic) or already in a
                fixed frame ("odom"; taken as it is).
            extrinsic: the base -> LiDAR pose for this scan (a dynamic TF); default the robot
                geometry's mount (`RobotGeometry.lidar_extrinsic`).
            learn: False skips the learning step (samples still queue).
            refresh_costmap: False leaves the costmap as it was (a drive that only collects
                samples needs none; the next cycle that asks refreshes it).
        """
        t_cycle = time.perf_counter()
        times: dict[str, float] = {}
        poses = [pose] if isinstance(pose, Pose) else list(pose or [])
        for p in poses:
            if not isinstance(p, Pose):
                raise InputError(f"pose must be a Pose, got {type(p).__name__}")
        if imu is not None and not isinstance(imu, ImuBatch):
            raise InputError(f"imu must be an ImuBatch, got {type(imu).__name__}")
        for p in sorted(poses, key=lambda q: q.stamp_s):
            if not _placeable(p):  # a glitch no map can hold: dropped, counted
                self.dropped["pose_out_of_range"] += 1
                continue
            kind = self._jump_kind(p)
            if kind is not None:
                self._reset_time(kind, p)
            self.generator.add_pose(p)
            self._recent_poses.add(p)
            if self._pose is None or p.stamp_s >= self._pose.stamp_s:
                self._pose = p
        if imu is not None and len(imu):
            if self._pose is not None:
                near = np.abs(imu.stamps_s - self._pose.stamp_s) <= self.config.max_clock_jump_s
                if not near.all():
                    self.dropped["imu_off_clock"] += int((~near).sum())
                    imu = ImuBatch(
                        imu.stamps_s[near],
                        imu.linear_acceleration[near],
                        imu.angular_velocity[near],
                    )
            self.generator.add_imu(imu)
        # Pairing first: it reads snapshots of earlier scans only (a patch comes from a map at
        # least lookback_m old), so it need not wait for this cycle's scan.
        t0 = time.perf_counter()
        new = self.generator.poll()
        self.samples_seen += len(new)
        self._queue.extend(new)
        self._recent.extend(new)
        times["supervision"] = (time.perf_counter() - t0) * 1e3
        if scan is not None:
            self._insert_scan(scan, extrinsic, times)
        # The learning step and the costmap touch disjoint data (the costmap is priced by its
        # own copy of the model): with `parallel_learning` the step runs on the helper thread
        # (torch releases the GIL) while this one refreshes the costmap; the cycle ends when
        # both are done. Taken after the map, so a scan refused above leaves the queue as it
        # was. At most one optimiser step a cycle: a new batch's (`observe`), or else, while
        # `replay_steps` remain after the last batch, one on a batch of the memory
        # (`rehearse`: a random memory batch, the ERU loss as for a new batch).
        step_future: Future[tuple[StepStats, float]] | None = None
        step = None
        todo: tuple[torch.Tensor, torch.Tensor, bool] | None = None
        learner = self.learner
        if learn and learner is not None and self.bins is not None:
            if len(self._queue) >= self.config.min_online_batch:
                batch = self._queue[: self.config.max_online_batch]
                self._queue = self._queue[self.config.max_online_batch :]
                x, y = samples_to_tensors(batch, self.bins)
                todo = (x, y, True)
                self._replay_left = self.config.replay_steps
            elif self._replay_left > 0 and len(learner.memory) > 0:
                x, y = learner.memory.sample(self.config.replay_batch)
                todo = (x, y, False)
                self._replay_left -= 1
        if todo is not None:
            if self.parallel_learning and self._executor is not None:
                step_future = self._executor.submit(self._learn, *todo)
            else:
                step, times["learning"] = self._learn(*todo)
        # The costmap is priced by its own copy of the model (`_pricing`), so it need not
        # wait for this cycle's step: the step's weights price the costmap from the next
        # cycle on (the same with and without `parallel_learning`).
        updated = False
        if refresh_costmap and self._dirty and self._cn is not None:
            t0 = time.perf_counter()
            self._refresh_costmap()
            updated = True
            times["costmap"] = (time.perf_counter() - t0) * 1e3
        if step_future is not None:
            step, times["learning"] = step_future.result()
        if step is not None:
            self.steps.append(step)
            self.step_count += 1
            self._reprice()
        self.cycles += 1
        if self.HEAP_TRIM_EVERY > 0 and self.cycles % self.HEAP_TRIM_EVERY == 0:
            self.heap_trims += release_free_heap()  # the learning thread is idle here
        times["cycle"] = (time.perf_counter() - t_cycle) * 1e3
        for k, v in times.items():
            self.timings[k].add(v)
        return CycleResult(len(new), step, updated, times)

    def _jump_kind(self, p: Pose) -> str | None:
        """ "clock" if `p` is stamped too far from the latest pose, "pose" if it lies too far
        from it for the time between them, else None (see ArteConfig)."""
        last = self._pose
        if last is None:
            return None
        cfg = self.config
        dt = p.stamp_s - last.stamp_s
        if abs(dt) > cfg.max_clock_jump_s:
            return "clock"
        (x0, y0, z0), (x1, y1, z1) = last.position, p.position
        if math.hypot(x1 - x0, y1 - y0, z1 - z0) > cfg.max_pose_jump_m + cfg.max_speed_mps * abs(
            dt
        ):
            return "pose"
        return None

    def _reset_time(self, kind: str, p: Pose) -> None:
        """One clock step or pose jump: the pairing starts afresh (no sample straddles it),
        the map history is forgotten, and after a pose jump the map too (its frame moved).

        Costs the same whatever the jump's size. Samples already formed stay queued."""
        last = self._pose
        assert last is not None
        self._forget(map_too=kind == "pose")
        self.time_resets[kind] += 1
        (x0, y0, _), (x1, y1, _) = last.position, p.position
        log.warning(
            "%s jump: pose at %.3f s (%.1f, %.1f) after %.3f s (%.1f, %.1f); pairing%s reset",
            kind, p.stamp_s, x1, y1, last.stamp_s, x0, y0,
            " and map" if kind == "pose" else " and map history",
        )  # fmt: skip

    def _forget(self, map_too: bool) -> None:
        """The pairing starts afresh (the generator's counts kept), the pose history is
        forgotten, and with `map_too` the map and the costmap built on it."""
        old = self.generator
        self.generator = SampleGenerator(old.config)
        self.generator.stats.update(old.stats)
        self._recent_poses.clear()
        self._pose = None
        if map_too:
            self.map = None
            self._cn = self._known = self._lethal = None
            self._costmap = None
            self._costmap_cache.reset()
            self._dirty = False

    def new_segment(self, kind: str = "clock") -> None:
        """Start a new clock segment (a bag split where its clock jumped: `arte bag process`):
        the pairing, the pose history and the map reset once, counted in `time_resets[kind]`,
        since the poses after a clock jump need not share the frame of those before. The
        learned model, the memory and the samples stay."""
        self._forget(map_too=True)
        self.time_resets[kind] += 1
        log.warning("clock segment: pairing and map reset at a clock jump of the bag")

    def _learn(self, x: torch.Tensor, y: torch.Tensor, new: bool) -> tuple[StepStats, float]:
        assert self.learner is not None
        t0 = time.perf_counter()
        step = self.learner.observe(x, y) if new else self.learner.rehearse(x, y)
        if not new:
            self.replays += 1
        return step, (time.perf_counter() - t0) * 1e3

    def _reprice(self) -> None:
        """Bring the costmap's model up to the learner's: the next refresh prices every cell
        with the new weights (the copy's versions change: `IncrementalCostmap`'s full pass)."""
        if self._pricing is not None and self.model is not None:
            with torch.no_grad():
                for dst, src in zip(
                    (*self._pricing.parameters(), *self._pricing.buffers()),
                    (*self.model.parameters(), *self.model.buffers()),
                    strict=True,
                ):
                    dst.copy_(src)
            self.reprices += 1
        self._dirty = True

    def close(self) -> None:
        """Stop the helper thread (also done when the object is collected); the loop goes on
        on one thread."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
            self._map_helper = None
            self.parallel_learning = False
            if self.map is not None:
                self.map.helper = None

    def __del__(self) -> None:
        executor = getattr(self, "_executor", None)
        if executor is not None:
            executor.shutdown(wait=False)

    def pose_at(self, stamp_s: float) -> Pose | None:
        """The odometry pose at `stamp_s`, interpolated between the kept poses (the nearest
        end pose outside them, if within `max_scan_pose_gap_s`); None if there is none."""
        return self._recent_poses.at(stamp_s, self.config.max_scan_pose_gap_s)

    def scan_to_map(self, scan: PointCloud, extrinsic: Pose | None = None) -> PointCloud | None:
        """Points of a scan in the map's (odometry) frame, returns from the robot's own body
        removed (and counted); None (counted in `scans_unplaced`) when no odometry pose lies
        near the scan's stamp.

        A scan in a fixed frame (`FIXED_FRAMES`) is taken as it is; a scan in any other frame
        is the LiDAR's, at `extrinsic` (default the robot's mount) on the base.
        """
        if not isinstance(scan, PointCloud):
            raise InputError(f"scan must be a PointCloud, got {type(scan).__name__}")
        if scan.frame in FIXED_FRAMES:
            self.last_scan_origin = None  # a merged or pre-placed cloud: no single origin
            return scan
        ext = extrinsic if extrinsic is not None else self.robot.lidar_extrinsic
        if not isinstance(ext, Pose):
            raise InputError(f"extrinsic must be a Pose, got {type(ext).__name__}")
        base = self.pose_at(scan.stamp_s)
        if base is None:
            self.scans_unplaced += 1
            return None
        body = ext.transform_points(scan.points)
        own = self.robot.body_box_mask(body, self.config.self_filter_margin_m)
        self.self_points += int(own.sum())
        ox, oy, oz = base.transform_points(np.array([ext.position]))[0]
        self.last_scan_origin = (float(ox), float(oy), float(oz))
        return PointCloud(body[~own], "base", scan.stamp_s).transformed(base, "odom")

    def _insert_scan(
        self, scan: PointCloud, extrinsic: Pose | None, times: dict[str, float]
    ) -> None:
        t0 = time.perf_counter()
        placed = self.scan_to_map(scan, extrinsic)
        pose = self._pose
        if pose is None:
            raise InputError("the first scan needs an odometry pose (pass pose=)")
        if placed is None:
            return
        base_z = pose.position[2]
        if self.map is None:
            self.map = GridMap(self.config.map, center_xy=pose.position[:2], robot_z=base_z)
        self.map.helper = self._map_helper
        self.map.move_to((pose.position[0], pose.position[1], base_z))
        self.map.mark_traversed(pose, self.robot)  # footprint supervision
        self.map.insert(placed, origin=self.last_scan_origin)
        self.scans += 1
        self.last_scan_map = placed
        t1 = time.perf_counter()
        times["map_insert"] = (t1 - t0) * 1e3
        lay, self._cn, self._lethal = self.map.cost_inputs()
        self._known = lay.known
        xy = (pose.position[0], pose.position[1])
        if self.generator.wants_snapshot(xy):
            self.generator.add_snapshot(
                MapSnapshot(self._cn, self._known, lay.spec, xy, scan.stamp_s)
            )
        self._dirty = True
        times["map_layers"] = (time.perf_counter() - t1) * 1e3

    def _refresh_costmap(self) -> None:
        assert self.map is not None and self._cn is not None
        assert self._known is not None and self._lethal is not None
        spec = self.map.spec
        model = self._pricing if self._pricing is not None else self.model
        if model is None:
            self._costmap = mean_costmap(
                self._cn, self._known, self._lethal, spec, self._costmap_cfg
            )
        else:
            with torch_threads(self.config.costmap_threads):
                if self.incremental_costmap:
                    if self._costmap_cache.config != self._costmap_cfg:  # settings changed
                        self._costmap_cache = IncrementalCostmap(self._costmap_cfg)
                    self._costmap = self._costmap_cache.update(
                        model, self._cn, self._known, self._lethal, spec
                    )
                else:
                    self._costmap = model_costmap(
                        model, self._cn, self._known, self._lethal, spec, self._costmap_cfg,
                        sparse=False,
                    )  # fmt: skip
        self._dirty = False

    def add_samples(self, samples: Sequence[Sample]) -> None:
        """Queue samples from elsewhere (a dataset, a replayed drive) for the next steps."""
        for s in samples:
            if not isinstance(s, Sample):
                raise InputError(f"add_samples needs Sample records, got {type(s).__name__}")
        self._queue.extend(samples)

    # -- state ------------------------------------------------------------------------------
    def state_dict(self, include_map: bool = False) -> dict[str, Any]:
        """The whole state as tensors and plain values: method, C_r bins, learner (model,
        optimizer, memory, counters, RNG states) or model, the loop's counters, the samples
        not yet learned from, and the map's moments if `include_map`."""
        return {
            "method": self.config.method,
            "num_classes": self.config.num_classes,
            "bins": list(self.bins.edges) if self.bins else None,
            "learner": self.learner.state_dict() if self.learner else None,
            "model": (
                {k: v.detach().clone() for k, v in self.model.state_dict().items()}
                if self.model is not None
                else None
            ),
            "counters": {
                "samples_seen": self.samples_seen,
                "scans": self.scans,
                "step_count": self.step_count,
            },
            "pending": pending_to_tensors(self._queue),
            "replay": {"left": self._replay_left},
            "map": map_to_tensors(self.map) if include_map and self.map is not None else None,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`'s output. Everything is validated first (keys, shapes,
        dtypes, finite values, bins against the classes, memory labels in range, the config);
        on any mismatch CheckpointError is raised and nothing has changed."""
        checked = check_state(state, self.config, self.learner, self.model)
        # Everything fits: apply (the learner's own loader still rolls back on failure).
        if self.learner is not None:
            self.learner.load_state_dict(state["learner"])
        elif self.model is not None:
            self.model.load_state_dict(state["model"])
        self.bins = checked.bins
        self._queue = checked.pending
        self._replay_left = checked.replay_left
        self.samples_seen, self.scans = checked.samples_seen, checked.scans
        self.step_count = checked.step_count
        if checked.map is not None:
            self.map = checked.map
            self.map.helper = self._map_helper
        self._reprice()

    def save(self, path: str | os.PathLike[str], include_map: bool = False) -> Path:
        """Write `state_dict()` to a file atomically (the map too if `include_map`)."""
        return write_state(path, self.state_dict(include_map))

    def load(self, path: str | os.PathLike[str]) -> None:
        """Resume from `save`'s file; CheckpointError naming the file and no change if it is
        corrupt or does not fit."""
        state = read_state(path)
        try:
            self.load_state_dict(state)
        except CheckpointError as exc:
            raise CheckpointError(f"{path}: {exc}") from exc

    # -- outputs ----------------------------------------------------------------------------
    @property
    def pose(self) -> Pose | None:
        """The latest odometry pose the loop took (None before the first, and after a reset)."""
        return self._pose

    @property
    def costmap(self) -> Costmap | None:
        """The latest costmap (None before the first scan)."""
        return self._costmap

    def recent_samples(self, n: int | None = None) -> list[Sample]:
        """The last `n` samples the generator produced (at most RECENT_KEPT are kept)."""
        items = list(self._recent)
        return items if n is None else items[len(items) - min(n, len(items)) :]

    @property
    def pending_samples(self) -> int:
        """Samples generated but not yet learned from."""
        return len(self._queue)

    def predict_cost(self, patches: np.ndarray) -> np.ndarray:
        """Cost in [0, 1] of (B, 3, N, N) patches under the current model, read as the costmap
        reads a cell (`CostmapConfig.readout`), or under the Mean rule; see
        `pipeline.offline.predict_cost`."""
        return predict_cost(self.model, self.bins, patches, self.config.costmap.readout)

    def stage_percentiles(self, q: float = 95.0) -> dict[str, float]:
        """The q-th percentile of each stage's wall time so far (every cycle, from a streaming
        histogram, within 0.5 %), milliseconds."""
        return {k: v.quantile(q) for k, v in self.timings.items() if v.count}


__all__ = ["STAGES", "Arte", "CycleResult", "configure_threads"]
