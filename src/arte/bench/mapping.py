"""`arte bench mapping`: grid map insertion throughput and layer latency, against numpy bincount."""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np

from arte.bench.timing import time_runs
from arte.core.threads import set_threads
from arte.core.types import F32, GridSpec, Pose
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, sample_surface, scan_heightfield


@dataclass(frozen=True, slots=True)
class MappingBenchResult:
    """Figures of one mapping benchmark run (medians over `runs`)."""

    points: int
    runs: int
    map_cells: int
    points_per_s: float
    reference_points_per_s: float
    ratio: float
    layers_ms: float
    layers_threads: int
    layers_ms_1thread: float
    scan_layers_ms: float
    scan_points: int
    scan_insert_ms: float
    """One scan's insert with its origin: points and the constraint evidence (rays walked)."""
    scan_insert_height_ms: float
    """The same with the height rule (`constraint="height"`: no evidence kept)."""
    cpu_count: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def bincount_reference(points: F32, spec: GridSpec, z_ref: float = 0.0) -> np.ndarray:
    """The plain numpy way: per-cell sums of the same 10 moments with `np.bincount`.

    Returns (10, H * W) float64. It does the same filtering (finite, inside) and the same
    cell-centred coordinates as the kernel, so the two compute the same numbers.
    """
    h, w = spec.shape
    p = points.astype(np.float64)
    fx = (p[:, 0] - spec.origin_xy[0]) / spec.resolution_m
    fy = (p[:, 1] - spec.origin_xy[1]) / spec.resolution_m
    ok = np.isfinite(p).all(axis=1) & (fx >= 0) & (fy >= 0) & (fx < w) & (fy < h)
    fx, fy, z = fx[ok], fy[ok], p[ok, 2] - z_ref
    j = fx.astype(np.int64)
    i = fy.astype(np.int64)
    dx = (fx - j - 0.5) * spec.resolution_m
    dy = (fy - i - 0.5) * spec.resolution_m
    idx = i * w + j
    weights = (None, dx, dy, z, dx * dx, dx * dy, dx * z, dy * dy, dy * z, z * z)
    return np.stack([np.bincount(idx, weights=wt, minlength=h * w) for wt in weights])


def run(points: int = 1_000_000, runs: int = 5, seed: int = 0) -> MappingBenchResult:
    """Insert `points` terrain points into the default map `runs` times; time layers too."""
    config = GridMapConfig()
    rng = np.random.default_rng(seed)
    half = config.size_m / 2 - 1e-3
    # Points of a rolling terrain in random order: the cache-unfriendly case.
    pts = sample_surface(DemoTerrain(seed), points, (-half, half, -half, half), rng, 0.01)

    gmap = GridMap(config)
    insert_s = time_runs(lambda: gmap.insert(pts), runs)
    ref_s = time_runs(lambda: bincount_reference(pts, gmap.spec), runs)

    def layers(refresh: bool = True) -> None:
        lay = gmap.layers(refresh=refresh)  # refresh: every cell, as after a jump or a load
        gmap.nature_cost(lay)
        gmap.constraint_mask(lay)

    threads = numba.get_num_threads()
    layers_s = time_runs(layers, max(runs, 10))
    set_threads(numba_threads=1)
    try:
        layers_1 = time_runs(layers, max(runs, 10))
        # The loop's case: one 16 x 1024 scan arrives, only what it touched is recomputed.
        terrain = DemoTerrain(seed)
        poses = [
            Pose.from_xyz_rpy(x, 0.0, float(terrain(np.array([x]), np.array([0.0]))[0]) + 0.6)
            for x in np.linspace(-1.0, 1.0, max(runs, 10) + 1)
        ]
        scans = [scan_heightfield(terrain, p, LidarModel(), rng) for p in poses]
        scan_s = []
        insert_scan_s = []
        for i, (scan, pose) in enumerate(zip(scans, poses, strict=True)):
            t0 = time.perf_counter()
            gmap.insert(scan, origin=pose.position)
            t1 = time.perf_counter()
            layers(refresh=False)
            if i:  # the first is a warm-up
                scan_s.append(time.perf_counter() - t1)
                insert_scan_s.append(t1 - t0)
        plain = GridMap(replace(config, constraint="height"))
        insert_height_s = []
        for i, (scan, pose) in enumerate(zip(scans, poses, strict=True)):
            t0 = time.perf_counter()
            plain.insert(scan, origin=pose.position)
            if i:
                insert_height_s.append(time.perf_counter() - t0)
    finally:
        set_threads(numba_threads=threads)
    pps = points / float(np.median(insert_s))
    ref = points / float(np.median(ref_s))
    return MappingBenchResult(
        points=points,
        runs=runs,
        map_cells=config.cells**2,
        points_per_s=pps,
        reference_points_per_s=ref,
        ratio=pps / ref,
        layers_ms=float(np.median(layers_s)) * 1e3,
        layers_threads=threads,
        layers_ms_1thread=float(np.median(layers_1)) * 1e3,
        scan_layers_ms=float(np.median(scan_s)) * 1e3,
        scan_points=int(np.median([len(sc) for sc in scans])),
        scan_insert_ms=float(np.median(insert_scan_s)) * 1e3,
        scan_insert_height_ms=float(np.median(insert_height_s)) * 1e3,
        cpu_count=os.cpu_count() or 1,
    )
