"""The ARTE loop (paper Algorithm 1): map, self-supervision, online learning, costmap.

`Arte.process` is fed whatever arrived since the last call (poses, IMU batches, a LiDAR scan)
from any source (the simulator, a bag, a ROS node) and runs one cycle:

1. the map follows the robot and takes the scan (returns from the robot's own body removed);
2. C_n is recomputed and, every `snapshot_spacing_m` of travel, snapshotted for supervision;
3. the sample generator pairs the streams into new {C_n, C_r} samples (B_on);
4. if enough arrived, one learning step: retrieve from memory (MIR for mir/eru), step (ERU loss
   for eru), update the reservoir;
5. the costmap is refreshed from the current C_n and model.
"""

from __future__ import annotations

import bisect
import contextlib
import ctypes
import ctypes.util
import logging
import math
import os
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np
import torch

from arte.core.costmap import Costmap
from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.core.stats import RunningStats
from arte.core.types import FIXED_FRAMES, MAX_COORD_M, ImuBatch, PointCloud, Pose, interpolate_pose
from arte.costmap.build import mean_costmap, model_costmap
from arte.learning.learners import Offline, OnlineLearner, make_learner
from arte.learning.records import StepStats
from arte.learning.wheelnet import WheelPatchNet
from arte.mapping.gridmap import GridMap
from arte.pipeline.config import LEARNING_METHODS, ArteConfig
from arte.pipeline.state import read_offline, read_state, write_offline, write_state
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


@dataclass(frozen=True, slots=True)
class OfflineModel:
    """The Off model: bins fitted on the offline costs and the trained weights.

    Attributes:
        bins: C_r classes.
        model_state: WheelPatchNet state dict.
        losses: mean training loss per epoch.
        samples: how many offline samples trained it.
    """

    bins: CostBins
    model_state: dict[str, torch.Tensor]
    losses: tuple[float, ...]
    samples: int


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def make_model(config: ArteConfig) -> WheelPatchNet:
    """A freshly initialised Π_θ for `config` (same seed, same weights)."""
    with _seeded(config.seed):
        return WheelPatchNet(
            config.num_classes, 3, config.patch_cells, config.model_width, config.model_wheel,
            config.model_width,
        )  # fmt: skip


def samples_to_tensors(
    samples: Sequence[Sample], bins: CostBins
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 3, N, N) float32 patches and (B,) int64 classes of `samples`."""
    if not samples:
        raise InputError("no samples")
    x = torch.from_numpy(np.stack([s.patch for s in samples]).astype(np.float32))
    y = torch.from_numpy(bins.classify([s.cost for s in samples]))
    return x, y


def train_offline(
    samples: Sequence[Sample],
    config: ArteConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> OfflineModel:
    """Fit the C_r bins on the offline costs and train the Off model (epochs of SGD)."""
    cfg = config or ArteConfig()
    if len(samples) < cfg.num_classes:
        raise InputError(f"need at least {cfg.num_classes} offline samples, got {len(samples)}")
    bins = CostBins.fit([s.cost for s in samples], cfg.num_classes)
    x, y = samples_to_tensors(samples, bins)
    model = make_model(cfg)
    n = cfg.patch_cells
    learner = Offline(model, (3, n, n), cfg.num_classes, cfg.offline, seed=cfg.seed)
    losses = learner.fit(x, y, progress=progress)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    return OfflineModel(bins, state, tuple(losses), len(samples))


def configure_threads(config: ArteConfig) -> None:
    """Set torch's intra-op threads (`torch_threads`, process-wide) and numba's threads
    (`map_threads`; numba's setting is per calling thread) for the loop. An explicit call (the
    CLI, the experiment runners, and the ROS node's worker thread make it), never a side effect
    of building an `Arte`: a program that embeds ARTE keeps its own settings unless it asks.
    Call it on the thread that runs `Arte.process`: in another thread numba uses every core,
    and its parallel reductions round differently. The costmap's dense pass switches to
    `costmap_threads` and back by itself."""
    torch.set_num_threads(config.torch_threads)
    numba.set_num_threads(min(config.map_threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def check_bins(bins: CostBins, config: ArteConfig) -> None:
    """ConfigError unless `bins` has `config.num_classes` classes."""
    if bins.k != config.num_classes:
        raise ConfigError(
            f"C_r bins have {bins.k} classes ({len(bins.edges)} edges); this ARTE has "
            f"num_classes={config.num_classes}"
        )


def check_model_state(state: object, config: ArteConfig) -> None:
    """ConfigError unless `state` has exactly the tensors (names, shapes, dtypes) of
    `make_model(config)`, all finite."""
    if not isinstance(state, Mapping):
        raise ConfigError(f"model state must be a mapping, got {type(state).__name__}")
    own = make_model(config).state_dict()
    if set(state) != set(own):
        raise ConfigError(
            f"model state has tensors {sorted(set(state) ^ set(own))} that this model "
            f"(model_width={config.model_width}) does not, or lacks them"
        )
    for k, v in own.items():
        w = state[k]
        if not isinstance(w, torch.Tensor) or w.shape != v.shape or w.dtype != v.dtype:
            got = tuple(w.shape) if isinstance(w, torch.Tensor) else type(w).__name__
            raise ConfigError(
                f"model tensor {k!r} is {got}, this model (model_width={config.model_width}, "
                f"num_classes={config.num_classes}) has {tuple(v.shape)}"
            )
        if w.is_floating_point() and not bool(torch.isfinite(w).all()):
            raise ConfigError(f"model tensor {k!r} holds NaN or inf")


def save_offline(model: OfflineModel, path: str | os.PathLike[str]) -> Path:
    """Write an Off model (bins, weights, training losses) to `path` atomically."""
    return write_offline(
        path,
        {
            "bins": list(model.bins.edges),
            "model": model.model_state,
            "losses": list(model.losses),
            "samples": model.samples,
        },
    )


def load_offline(path: str | os.PathLike[str]) -> OfflineModel:
    """Read `save_offline`'s file; CheckpointError naming the file if it is not one. (Its fit
    to a config is checked when an `Arte` takes it.)"""
    obj = read_offline(path)
    try:
        model = obj["model"]
        if not isinstance(model, Mapping) or not all(
            isinstance(v, torch.Tensor) for v in model.values()
        ):
            raise CheckpointError("its model is not a mapping of tensors")
        return OfflineModel(
            CostBins(tuple(float(e) for e in obj["bins"])),
            dict(model),
            tuple(float(v) for v in obj["losses"]),
            int(obj["samples"]),
        )
    except Exception as exc:
        raise CheckpointError(f"{path}: malformed Off model ({exc})") from exc


def _find_malloc_trim() -> Callable[[int], int] | None:
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


_MALLOC_TRIM = _find_malloc_trim()


def release_free_heap() -> bool:
    """Give the C heap's free pages back to the system (glibc's `malloc_trim(0)`: every arena,
    not only the top); False where there is no glibc (nothing done).

    Without it the main arena grows by a megabyte now and then while the heap in use stays
    flat: fragmentation, not a leak (a 90-minute soak: RSS +4.6 MiB per simulated hour after
    20 minutes, the `[heap]` mapping +2.2 MiB in 19 minutes, C heap in use flat). A likely
    cause: the loop's transient map arrays (up to about 2 MiB each, every cycle) come from the
    heap once glibc's dynamic mmap threshold has risen above them.
    """
    if _MALLOC_TRIM is None:
        return False
    _MALLOC_TRIM(0)
    return True


def _placeable(p: Pose) -> bool:
    """Whether a map can be centred at `p`: a position within +-MAX_COORD_M and a finite stamp
    (any size: a robot's clock reads about 1.7e9 s since 1970; the loop's clock checks handle
    its jumps)."""
    x, y, z = p.position
    return math.isfinite(p.stamp_s) and all(
        math.isfinite(v) and abs(v) <= MAX_COORD_M for v in (x, y, z)
    )


def _map_to_tensors(gmap: GridMap) -> dict[str, Any]:
    return {
        k: torch.from_numpy(v)
        if isinstance(v, np.ndarray)
        else (list(v) if isinstance(v, tuple) else v)
        for k, v in gmap.state_dict().items()
    }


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
    steps at the loop's 2.7 samples/s. (4096 took 4 hours to fill: the 60-minute soak read the
    filling ring, about 6 Python blocks a step, as 1.3 MiB/h of growth.)"""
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
        if cfg.method != "mean" and offline is None:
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
        if cfg.method != "mean":
            assert offline is not None
            self.model = make_model(cfg)
            self.model.load_state_dict(offline.model_state)
            if cfg.method in LEARNING_METHODS:
                n = cfg.patch_cells
                self.learner = make_learner(
                    cfg.method, self.model, (3, n, n), cfg.num_classes, cfg.ocl, seed=cfg.seed
                )
            else:
                self.model.eval()
        self._executor: ThreadPoolExecutor | None = (
            ThreadPoolExecutor(1, thread_name_prefix="arte-learn")
            if cfg.parallel_learning and self.learner is not None
            else None
        )
        self._queue: list[Sample] = []
        self._recent: deque[Sample] = deque(maxlen=self.RECENT_KEPT)
        self._pose: Pose | None = None
        self._cn: np.ndarray | None = None
        self._known: np.ndarray | None = None
        self._lethal: np.ndarray | None = None
        self._costmap: Costmap | None = None
        self._dirty = False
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
        self._recent_poses: deque[Pose] = deque(maxlen=self.POSES_KEPT)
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
            self._add_recent_pose(p)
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
        # The learning step and the map update touch disjoint data: with
        # `parallel_learning` the step runs on a second thread (torch and the numba kernels
        # release the GIL) while this one takes the scan; the costmap waits for both.
        step_future: Future[tuple[StepStats, float]] | None = None
        step = None
        if (
            learn
            and self.learner is not None
            and self.bins is not None
            and len(self._queue) >= self.config.min_online_batch
        ):
            batch = self._queue[: self.config.max_online_batch]
            self._queue = self._queue[self.config.max_online_batch :]
            x, y = samples_to_tensors(batch, self.bins)
            if self._executor is not None:
                step_future = self._executor.submit(self._learn, x, y)
            else:
                step, times["learning"] = self._learn(x, y)
        if scan is not None:
            self._insert_scan(scan, extrinsic, times)
        if step_future is not None:
            step, times["learning"] = step_future.result()
        if step is not None:
            self.steps.append(step)
            self.step_count += 1
            self._dirty = True
        updated = False
        if self._dirty and self._cn is not None:
            t0 = time.perf_counter()
            self._refresh_costmap()
            updated = True
            times["costmap"] = (time.perf_counter() - t0) * 1e3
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
        old = self.generator
        self.generator = SampleGenerator(old.config)
        self.generator.stats.update(old.stats)
        self._recent_poses.clear()
        self._pose = None
        if kind == "pose":
            self.map = None
            self._cn = self._known = self._lethal = None
            self._costmap = None
            self._dirty = False
        self.time_resets[kind] += 1
        (x0, y0, _), (x1, y1, _) = last.position, p.position
        log.warning(
            "%s jump: pose at %.3f s (%.1f, %.1f) after %.3f s (%.1f, %.1f); pairing%s reset",
            kind, p.stamp_s, x1, y1, last.stamp_s, x0, y0,
            " and map" if kind == "pose" else " and map history",
        )  # fmt: skip

    def _learn(self, x: torch.Tensor, y: torch.Tensor) -> tuple[StepStats, float]:
        assert self.learner is not None
        t0 = time.perf_counter()
        step = self.learner.observe(x, y)
        return step, (time.perf_counter() - t0) * 1e3

    def close(self) -> None:
        """Stop the learning thread (also done when the object is collected)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def __del__(self) -> None:
        executor = getattr(self, "_executor", None)
        if executor is not None:
            executor.shutdown(wait=False)

    def _add_recent_pose(self, p: Pose) -> None:
        """Keep the last poses, sorted by stamp, to place scans by interpolation (TF's job)."""
        buf = self._recent_poses
        if not buf or p.stamp_s > buf[-1].stamp_s:
            buf.append(p)
            return
        items = sorted([*buf, p], key=lambda q: q.stamp_s)
        buf.clear()
        buf.extend(items[-buf.maxlen :] if buf.maxlen else items)

    def pose_at(self, stamp_s: float) -> Pose | None:
        """The odometry pose at `stamp_s`, interpolated between the kept poses (the nearest
        end pose outside them, if within `max_extrapolation_s`); None if there is none."""
        buf = self._recent_poses
        if not buf:
            return None
        limit = self.config.max_scan_pose_gap_s
        if stamp_s <= buf[0].stamp_s:
            return buf[0] if buf[0].stamp_s - stamp_s <= limit else None
        if stamp_s >= buf[-1].stamp_s:
            return buf[-1] if stamp_s - buf[-1].stamp_s <= limit else None
        stamps = [q.stamp_s for q in buf]
        i = bisect.bisect_right(stamps, stamp_s)
        a, b = buf[i - 1], buf[i]
        if b.stamp_s - a.stamp_s > 2 * limit:
            return None
        return interpolate_pose(a, b, stamp_s)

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
        self.map.move_to((pose.position[0], pose.position[1], base_z))
        self.map.mark_traversed(pose, self.robot)  # footprint supervision
        self.map.insert(placed, origin=self.last_scan_origin)
        self.scans += 1
        self.last_scan_map = placed
        t1 = time.perf_counter()
        times["map_insert"] = (t1 - t0) * 1e3
        lay = self.map.layers()
        self._cn = self.map.nature_cost(lay)
        self._known = lay.known
        self._lethal = self.map.constraint_mask(lay)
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
        if self.model is None:
            self._costmap = mean_costmap(
                self._cn, self._known, self._lethal, spec, self._costmap_cfg
            )
        else:
            threads = torch.get_num_threads()
            if self.config.costmap_threads != threads:
                torch.set_num_threads(self.config.costmap_threads)
            try:
                self._costmap = model_costmap(
                    self.model, self._cn, self._known, self._lethal, spec, self._costmap_cfg
                )
            finally:
                if self.config.costmap_threads != threads:
                    torch.set_num_threads(threads)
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
        pending = self._queue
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
            "pending": {
                "patch": torch.from_numpy(np.stack([s.patch for s in pending]))
                if pending
                else torch.zeros(0),
                "meta": torch.tensor(
                    [
                        [s.cost, s.stamp_s, s.x, s.y, s.yaw_rad, s.speed_mps, s.known_fraction]
                        for s in pending
                    ],
                    dtype=torch.float64,
                ).reshape(-1, 7),
            },
            "map": _map_to_tensors(self.map) if include_map and self.map is not None else None,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`'s output. Everything is validated first (keys, shapes,
        dtypes, finite values, bins against the classes, memory labels in range, the config);
        on any mismatch CheckpointError is raised and nothing has changed."""
        if not isinstance(state, Mapping):
            raise CheckpointError(f"state must be a mapping, got {type(state).__name__}")
        cfg = self.config
        if state.get("method") != cfg.method or state.get("num_classes") != cfg.num_classes:
            raise CheckpointError(
                f"state is for method {state.get('method')!r} with {state.get('num_classes')} "
                f"classes; this ARTE runs {cfg.method!r} with {cfg.num_classes}"
            )
        try:
            bins = None
            if state.get("bins") is not None:
                bins = CostBins(tuple(float(e) for e in state["bins"]))
                check_bins(bins, cfg)
            pend = state["pending"]
            meta, patches = pend["meta"], pend["patch"]
            n = self.config.patch_cells
            if isinstance(meta, torch.Tensor) and meta.numel() == 0:
                meta = meta.reshape(0, 7)
            if not isinstance(meta, torch.Tensor) or meta.ndim != 2 or meta.shape[1] != 7:
                raise CheckpointError("pending samples: meta is not a (P, 7) tensor")
            if meta.shape[0] and (
                not isinstance(patches, torch.Tensor)
                or tuple(patches.shape) != (meta.shape[0], 3, n, n)
                or not bool(torch.isfinite(patches).all())
                or not bool(torch.isfinite(meta[:, 0]).all())
            ):
                raise CheckpointError(f"pending samples: patches are not finite (P, 3, {n}, {n})")
            pending = [
                Sample(patches[i].numpy().astype(np.float32), *(float(v) for v in meta[i].tolist()))
                for i in range(meta.shape[0])
            ]
            counters = state["counters"]
            samples_seen, scans = int(counters["samples_seen"]), int(counters["scans"])
            step_count = int(counters.get("step_count", 0))
            if min(samples_seen, scans, step_count) < 0:
                raise CheckpointError(f"negative counters {dict(counters)}")
            probe: GridMap | None = None
            if state.get("map") is not None:
                probe = GridMap(cfg.map)
                probe.load_state_dict(
                    {
                        k: v.numpy() if isinstance(v, torch.Tensor) else v
                        for k, v in state["map"].items()
                    }
                )
            if self.learner is not None:
                if not isinstance(state.get("learner"), Mapping):
                    raise CheckpointError("state has no learner")
                self.learner.check_state(state["learner"])
            elif self.model is not None:
                check_model_state(state.get("model"), cfg)
        except CheckpointError:
            raise
        except InputError as exc:
            raise CheckpointError(str(exc)) from exc
        except Exception as exc:
            raise CheckpointError(f"malformed ARTE state ({type(exc).__name__}: {exc})") from exc
        # Everything fits: apply (the learner's own loader still rolls back on failure).
        if self.learner is not None:
            self.learner.load_state_dict(state["learner"])
        elif self.model is not None:
            self.model.load_state_dict(state["model"])
        self.bins = bins
        self._queue = pending
        self.samples_seen, self.scans, self.step_count = samples_seen, scans, step_count
        if probe is not None:
            self.map = probe
        self._dirty = True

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
        """Expected cost in [0, 1] of (B, 3, N, N) patches under the current model (or the Mean
        rule)."""
        p = np.asarray(patches, dtype=np.float32)
        if p.ndim != 4 or p.shape[1] != 3:
            raise InputError(f"patches must have shape (B, 3, N, N), got {p.shape}")
        if self.model is None:
            return p.mean(axis=(1, 2, 3))
        assert self.bins is not None
        was = self.model.training
        self.model.eval()
        try:
            with torch.no_grad():
                probs = torch.softmax(self.model(torch.from_numpy(p)), dim=1).numpy()
        finally:
            self.model.train(was)
        return self.bins.expected_cost(probs)

    def stage_percentiles(self, q: float = 95.0) -> dict[str, float]:
        """The q-th percentile of each stage's wall time so far (every cycle, from a streaming
        histogram, within 0.5 %), milliseconds."""
        return {k: v.quantile(q) for k, v in self.timings.items() if v.count}
