"""`arte bench cycle`: latency of each stage of the ARTE loop, and of the whole cycle.

A drive at 1 m/s over the synthetic demo terrain feeds the loop as a robot would: a 16 x 1024
LiDAR scan per cycle (10 Hz), odometry at 50 Hz, IMU at 200 Hz. The scans are ray-marched in
advance (their cost is the sensor's, not ARTE's) and the IMU is gravity plus noise (its content
does not change the timing). The learner is ERU (MIR retrieval + the ERU loss), started from an
Off model trained on a few samples; the memory is filled before timing so every step replays 10.

The reference, measured in the same run, is the plain way to do the two map-sized stages: a
numpy `bincount` of the same moments for the insert, and the paper's costmap patchifier (cut
every patch at the stride, run the model on the batch) for the costmap.

The loop as it was before issue 32 runs beside the loop in the same run: a second `Arte` of
the same configuration and seed on one core (`cores=1`: no helper thread) with
`incremental_costmap=False` (the dense pass over every cell every cycle), fed the same inputs in
the same cycles (the two alternate which goes first), so it learns the same steps and must
publish the same costmap: its stages' p50 / p95 (`full_*`), the ratios, and the largest
difference of the two costmaps are reported. The loop itself runs on its share of the machine
(`ArteConfig.cores`, default; `cores` in the output).

The top-level figures are the worst case: `min_online_batch=1`, an optimiser step on a new
batch in every cycle that brings a sample. The same drive on `ArteConfig`'s default (a batch per
10 samples, `replay_steps` steps on the memory between) is reported beside it (`default_*`; no
comparison loop). For both, the process's CPU time a cycle (every thread's: the work, whatever
its arrangement on the cores) and `cycle_floor_*`: that CPU time over the loop's cores, the
least wall time a cycle of that work can take on them.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import torch

from arte.bench.mapping import bincount_reference
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.costmap.build import CostmapConfig, model_costmap
from arte.mapping.config import GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import train_offline
from arte.supervision.generator import Sample

SPEED_MPS = 1.0
SCAN_HZ = 10.0
POSE_HZ = 50.0
IMU_HZ = 200.0


@dataclass(frozen=True, slots=True)
class CycleBench:
    """Latency figures of one configuration (milliseconds)."""

    map_cells: int  # per side
    stride_cells: int
    cycles: int
    cores: int  # the loop's (`Arte.cores`)
    cycle_p50_ms: float
    cycle_p95_ms: float
    stage_p50_ms: dict[str, float]
    stage_p95_ms: dict[str, float]
    stage_runs: dict[str, int]
    reference_insert_p50_ms: float
    reference_costmap_p50_ms: float
    insert_ratio: float
    costmap_ratio: float
    full_cycle_p50_ms: float = math.nan
    full_cycle_p95_ms: float = math.nan
    full_stage_p50_ms: dict[str, float] = field(default_factory=dict)
    full_stage_p95_ms: dict[str, float] = field(default_factory=dict)
    costmap_passes: dict[str, int] = field(default_factory=dict)
    costmap_max_abs_diff: float = math.nan
    min_online_batch: int = 1
    cycle_cpu_p50_ms: float = math.nan  # CPU time of the process (all its threads) a cycle
    cycle_cpu_p95_ms: float = math.nan


@dataclass(frozen=True, slots=True)
class Threads:
    """How the loop uses the cores (the ArteConfig fields of the same names; their defaults)."""

    map_threads: int = 1
    costmap_threads: int = 1
    parallel_learning: bool | None = None
    cores: int = 0


def _scans(terrain: DemoTerrain, n: int, lidar: LidarModel) -> list[tuple[Pose, np.ndarray]]:
    out = []
    rng = np.random.default_rng(0)
    for k in range(n):
        x = -4.0 + k * SPEED_MPS / SCAN_HZ
        zg = float(terrain(np.array([x]), np.array([0.0]))[0])
        pose = Pose.from_xyz_rpy(x + 0.1, 0.0, zg + 0.165 + 0.45)
        pts = scan_heightfield(terrain, pose, lidar, rng)
        local = (pts - np.asarray(pose.position, np.float32)).astype(np.float32)
        out.append((pose, local))
    return out


def _patchifier_costmap(arte: Arte) -> None:
    """The plain costmap: cut every cell's footprint mosaic, classify the batch."""
    assert arte.model is not None and arte._cn is not None and arte.map is not None
    assert arte._known is not None and arte._lethal is not None
    model_costmap(
        arte.model,
        arte._cn,
        arte._known,
        arte._lethal,
        arte.map.spec,
        arte.config.costmap,
        plain=True,
    )


def run_one(
    map_size_m: float,
    stride_cells: int,
    cycles: int,
    scans: list[tuple[Pose, np.ndarray]],
    seed: int = 0,
    threads: Threads | None = None,
    compare: bool = True,
    min_online_batch: int | None = 1,
) -> CycleBench:
    """Time `cycles` cycles of ERU for one map size and costmap stride; with `compare`, the
    whole-recompute loop beside it (the module docstring). `min_online_batch` 1 (the worst
    case: a learning step on a new batch in every cycle with a new sample), or None for
    `ArteConfig`'s default (a batch per 10 samples, replay steps between)."""
    th = threads or Threads()
    grid = GridMapConfig(size_m=map_size_m)
    mob = ArteConfig().min_online_batch if min_online_batch is None else min_online_batch
    cfg = ArteConfig(
        method="eru",
        map=grid,
        costmap=CostmapConfig(stride_m=stride_cells * grid.resolution_m),
        min_online_batch=mob,
        parallel_learning=th.parallel_learning,
        map_threads=th.map_threads,
        costmap_threads=th.costmap_threads,
        cores=th.cores,
        seed=seed,
    )
    rng = np.random.default_rng(seed)
    warm = [
        Sample(rng.uniform(0, 1, (3, 10, 10)).astype(np.float32), float(c), 0, 0, 0, 0, 1, 1)
        for c in rng.uniform(0, 2, 200)
    ]
    configure_threads(cfg)
    off = train_offline(warm, replace(cfg, offline=replace(cfg.offline, epochs=2)))
    arte = Arte(cfg, off)
    loops = [arte]
    if compare:  # the loop before issue 32: one core, the dense pass every cycle
        full = Arte(replace(cfg, cores=1, parallel_learning=False, costmap_threads=1), off)
        full.incremental_costmap = False
        loops.append(full)
    for a in loops:
        for i in range(0, 200, 10):  # fill the memory: every timed step replays a full batch
            a.add_samples(warm[i : i + 10])
            a.process()
        for v in a.timings.values():
            v.clear()
    diff = 0.0
    ref_insert: list[float] = []
    ref_costmap: list[float] = []
    cpu: list[float] = []  # the loop's process CPU time a cycle, ms
    t = 0.0
    imu_rng = np.random.default_rng(1)
    extrinsic_inv = arte.robot.lidar_extrinsic.inverse()
    warm_cycles = 5  # untimed cycles first: numba's cached kernels load on first use
    for k in range(cycles + warm_cycles):
        if k == warm_cycles:
            for a in loops:
                for v in a.timings.values():
                    v.clear()
            inc = arte._costmap_cache
            passes0 = (inc.full_passes, inc.partial_passes)
            reasons0 = dict(inc.full_reasons)
            diff = 0.0
            ref_insert.clear()
            ref_costmap.clear()
            cpu.clear()
        pose_s, local = scans[k % len(scans)]
        lap = k // len(scans)
        shift = np.float32(lap * len(scans) * SPEED_MPS / SCAN_HZ)
        n_imu = int(IMU_HZ / SCAN_HZ)
        ts = t + (np.arange(n_imu) + 1) / IMU_HZ
        acc = np.zeros((n_imu, 3), np.float32)
        acc[:, 2] = 9.81 + imu_rng.normal(0, 0.3, n_imu)
        imu = ImuBatch(ts, acc, imu_rng.normal(0, 0.02, (n_imu, 3)).astype(np.float32))
        t += 1.0 / SCAN_HZ
        lidar_pose = Pose(
            (pose_s.position[0] + float(shift), pose_s.position[1], pose_s.position[2]),
            pose_s.orientation,
            t,
        )
        # The odometry of the base (odom frame = the scans' frame), at POSE_HZ, the last at
        # the scan's stamp: ARTE places the scan with it and the extrinsic.
        base_at_scan = lidar_pose.compose(extrinsic_inv)
        poses = []
        n_pose = int(POSE_HZ / SCAN_HZ)
        for j in range(n_pose):
            dt = (j + 1 - n_pose) / POSE_HZ
            bx, by, bz = base_at_scan.position
            poses.append(Pose((bx + SPEED_MPS * dt, by, bz), base_at_scan.orientation, t + dt))
        scan = PointCloud(local, "lidar", t)
        for a in loops if k % 2 == 0 else loops[::-1]:
            c0 = time.process_time()
            a.process(pose=poses, imu=imu, scan=scan)
            if a is arte:  # every thread's work is joined when `process` returns
                cpu.append((time.process_time() - c0) * 1e3)
        if compare:
            ours, theirs = arte.costmap, loops[1].costmap
            assert ours is not None and theirs is not None
            diff = max(
                diff,
                float(np.abs(ours.cost - theirs.cost).max()),
                float(np.abs(ours.uncertainty - theirs.uncertainty).max()),
                float(
                    (ours.lethal != theirs.lethal).any() | (ours.unknown != theirs.unknown).any()
                ),
            )
        # The plain reference of the two map-sized stages, on the same data.
        world = scan.to_world(lidar_pose).points
        t0 = time.perf_counter()
        assert arte.map is not None
        bincount_reference(world, arte.map.spec)
        ref_insert.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        _patchifier_costmap(arte)
        ref_costmap.append((time.perf_counter() - t0) * 1e3)
    tm = arte.timings
    p50 = {k: v.quantile(50) for k, v in tm.items() if v.count and k != "cycle"}
    p95 = {k: v.quantile(95) for k, v in tm.items() if v.count and k != "cycle"}
    runs = {k: v.count for k, v in tm.items() if k != "cycle"}
    ri, rc = float(np.median(ref_insert)), float(np.median(ref_costmap))
    inc = arte._costmap_cache
    extra: dict[str, object] = {
        "costmap_passes": {
            "full": inc.full_passes - passes0[0],
            "partial": inc.partial_passes - passes0[1],
            # why the full passes were full (`IncrementalCostmap.full_reasons`)
            **{
                f"full_{k}": v - reasons0.get(k, 0)
                for k, v in inc.full_reasons.items()
                if v > reasons0.get(k, 0)
            },
        }
    }
    if compare:
        ft = loops[1].timings
        extra.update(
            full_cycle_p50_ms=ft["cycle"].quantile(50),
            full_cycle_p95_ms=ft["cycle"].quantile(95),
            full_stage_p50_ms={
                k: v.quantile(50) for k, v in ft.items() if v.count and k != "cycle"
            },
            full_stage_p95_ms={
                k: v.quantile(95) for k, v in ft.items() if v.count and k != "cycle"
            },
            costmap_max_abs_diff=diff,
        )
    return CycleBench(
        map_cells=cfg.map.cells,
        stride_cells=stride_cells,
        cycles=cycles,
        cores=arte.cores,
        cycle_p50_ms=tm["cycle"].quantile(50),
        cycle_p95_ms=tm["cycle"].quantile(95),
        stage_p50_ms=p50,
        stage_p95_ms=p95,
        stage_runs=runs,
        reference_insert_p50_ms=ri,
        reference_costmap_p50_ms=rc,
        insert_ratio=ri / p50.get("map_insert", math.nan),
        costmap_ratio=rc / p50.get("costmap", math.nan),
        min_online_batch=mob,
        cycle_cpu_p50_ms=float(np.percentile(cpu, 50)),
        cycle_cpu_p95_ms=float(np.percentile(cpu, 95)),
        **extra,  # type: ignore[arg-type]
    )


def _ratio(before: dict[str, float], after: dict[str, float], stage: str) -> float:
    """before[stage] / after[stage] (NaN where either is missing)."""
    return before.get(stage, math.nan) / after.get(stage, math.nan)


def run(cycles: int = 100, sweep: bool = True, threads: Threads | None = None) -> dict[str, object]:
    """The default configuration (400 x 400 map, stride 5) and, with `sweep`, 200 / 800 maps
    and stride 1. Returns one JSON-able dict; its top level describes the default."""
    terrain = DemoTerrain(0, size_m=40.0)
    scans = _scans(terrain, min(20, cycles), LidarModel())
    th = threads or Threads()
    main = run_one(20.0, 5, cycles, scans, threads=th)
    default = run_one(20.0, 5, cycles, scans, threads=th, compare=False, min_online_batch=None)
    out: dict[str, object] = {
        "cycle_p50_ms": main.cycle_p50_ms,
        "cycle_p95_ms": main.cycle_p95_ms,
        # the work: CPU time a cycle (all threads), and the least wall time it can take on the
        # loop's cores (CPU / cores: every core busy for the whole cycle)
        "cycle_cpu_p50_ms": main.cycle_cpu_p50_ms,
        "cycle_cpu_p95_ms": main.cycle_cpu_p95_ms,
        "cycle_floor_p50_ms": main.cycle_cpu_p50_ms / main.cores,
        "cycle_floor_p95_ms": main.cycle_cpu_p95_ms / main.cores,
        # ArteConfig's default min_online_batch (10), the same drive: what a robot's loop does
        "default_min_online_batch": default.min_online_batch,
        "default_cycle_p50_ms": default.cycle_p50_ms,
        "default_cycle_p95_ms": default.cycle_p95_ms,
        "default_cycle_cpu_p50_ms": default.cycle_cpu_p50_ms,
        "default_cycle_cpu_p95_ms": default.cycle_cpu_p95_ms,
        "default_learning_cycles": default.stage_runs.get("learning", 0),
        "default_costmap_passes": default.costmap_passes,
        **{f"{k}_p95_ms": v for k, v in main.stage_p95_ms.items()},
        **{f"{k}_p50_ms": v for k, v in main.stage_p50_ms.items()},
        "stage_runs": main.stage_runs,
        "reference_insert_p50_ms": main.reference_insert_p50_ms,
        "reference_costmap_p50_ms": main.reference_costmap_p50_ms,
        "insert_ratio": main.insert_ratio,
        "costmap_ratio": main.costmap_ratio,
        "cores": main.cores,
        # the loop before issue 32 (one core, whole recompute), same run: before / after
        "full_cycle_p50_ms": main.full_cycle_p50_ms,
        "full_cycle_p95_ms": main.full_cycle_p95_ms,
        "full_stage_p50_ms": main.full_stage_p50_ms,
        "full_stage_p95_ms": main.full_stage_p95_ms,
        "costmap_speedup_p50": _ratio(main.full_stage_p50_ms, main.stage_p50_ms, "costmap"),
        "costmap_speedup_p95": _ratio(main.full_stage_p95_ms, main.stage_p95_ms, "costmap"),
        "layers_speedup_p50": _ratio(main.full_stage_p50_ms, main.stage_p50_ms, "map_layers"),
        "cycle_speedup_p50": main.full_cycle_p50_ms / main.cycle_p50_ms,
        "cycle_speedup_p95": main.full_cycle_p95_ms / main.cycle_p95_ms,
        "costmap_passes": main.costmap_passes,
        "costmap_max_abs_diff": main.costmap_max_abs_diff,
        "cycles": cycles,
        "torch_threads": torch.get_num_threads(),
        **{f"asked_{k}" if k == "cores" else k: v for k, v in asdict(th).items()},
    }
    if sweep:
        rows = [asdict(main), asdict(default)]
        for size, stride in ((10.0, 5), (40.0, 5), (20.0, 1)):
            rows.append(
                asdict(
                    run_one(size, stride, max(20, cycles // 4), scans, threads=th, compare=False)
                )
            )
        out["sweep"] = rows
    return out
