"""`arte bench mapping`: grid map insertion throughput and layer latency, against numpy bincount."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np

from arte.bench.timing import time_runs
from arte.core.threads import set_threads
from arte.core.types import F32, GridSpec, Pose
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, sample_surface, scan_heightfield

FLOAT_MAX = float(np.finfo(np.float64).max)


@dataclass(frozen=True, slots=True)
class MappingBenchResult:
    """Figures of one mapping benchmark run (medians over `runs`).

    The 1 M-point insert is timed as the bench always did it, without a LiDAR origin (the
    constraint evidence counts every return as near and the call as one scan; no rays), and
    again with an origin at the map's centre (rays walked, `GridMapConfig.ray_stride`). The
    inserts and both references run alternately, one run of each in turn, so that a loaded
    machine slows them alike.
    """

    points: int
    runs: int
    map_cells: int
    points_per_s: float
    """The insert without an origin (near returns and scans counted, no rays), 1 thread."""
    reference_points_per_s: float
    """`bincount_reference`: the float64 numpy bincount of the same 10 moments."""
    ratio: float
    """points_per_s / reference_points_per_s."""
    lean_reference_points_per_s: float
    """`LeanReference`: the leanest numpy bincount of the same 10 moments."""
    lean_ratio: float
    """points_per_s / lean_reference_points_per_s."""
    origin_points_per_s: float
    """The same insert with the LiDAR's origin: the rays' free-space evidence walked too."""
    origin_lean_ratio: float
    """origin_points_per_s / lean_reference_points_per_s (the references walk no rays)."""
    origin_rays: int
    """Rays walked per insert with the origin."""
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

    def rows(self) -> list[tuple[str, str]]:
        """(measure, value) rows of the text report."""
        m = 1e6
        return [
            ("insert, ours, no origin (M points/s, 1 thread)", f"{self.points_per_s / m:.1f}"),
            (
                "insert, ours, with its origin: rays (M points/s)",
                f"{self.origin_points_per_s / m:.1f}",
            ),
            ("  rays walked per insert", f"{self.origin_rays:,}"),
            ("float64 numpy bincount (M points/s)", f"{self.reference_points_per_s / m:.1f}"),
            ("lean numpy bincount (M points/s)", f"{self.lean_reference_points_per_s / m:.1f}"),
            ("ratio ours / float64 bincount", f"{self.ratio:.2f}x"),
            ("ratio ours / lean bincount", f"{self.lean_ratio:.2f}x"),
            ("ratio ours with origin / lean bincount", f"{self.origin_lean_ratio:.2f}x"),
            (
                f"layers + C_n + constraint, {self.layers_threads} threads (ms)",
                f"{self.layers_ms:.2f}",
            ),
            ("layers + C_n + constraint, 1 thread (ms)", f"{self.layers_ms_1thread:.2f}"),
            (
                f"  the same after one scan ({self.scan_points:,} points), incremental, 1 thread (ms)",
                f"{self.scan_layers_ms:.2f}",
            ),
            (
                "  that scan's insert with its rays (constraint evidence, ms)",
                f"{self.scan_insert_ms:.2f}",
            ),
            (
                "  that scan's insert, height rule (no evidence, ms)",
                f"{self.scan_insert_height_ms:.2f}",
            ),
        ]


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


class LeanReference:
    """The leanest plain numpy we found for the same 10 moments of the same points (finite,
    inside, z in [z_lo, z_hi]): `reference(points, spec)` returns (10, H * W) float64. Each
    point's terms are the kernel's float64 expressions and `np.bincount` adds them in the
    cloud's order, so on an empty map the moments equal `GridMap`'s to the bit.

    What makes it lean, each choice measured on the bench's 1 M points (2-core machine):
    - its buffers are kept from call to call: allocated anew (one 8 MB temporary an
      operation) the same code took 53 ms instead of 38, most of it faulting fresh pages in
      (4,089 page faults a call against 85);
    - one float64 copy per coordinate, then in place: the scale, the cell-centred offsets
      (x - j - 0.5) * res, the flat cell index i * W + j;
    - the validity test as six comparisons and no `isfinite` pass (NaN fails every
      comparison, ±inf a bound: the band's bounds are finite), the compaction only when a
      point is dropped;
    - one flat `intp` index for all ten bincounts (`np.bincount` copies an index of any other
      integer type, and float32 weights: float32 coordinates measured slower, 17 against
      26 M points/s);
    - the six products through one reused buffer; `np.bincount` rather than `np.add.at` into
      the moments (1-D: the same speed; (N, 10) rows at once: 100 times slower), no sort
      (an argsort alone costs more than the ten bincounts).
    Its ten bincounts are most of its time (about 2.7 ms each, a minimum and a maximum pass
    over the index included); the rest is the dozen elementwise passes.
    """

    def __init__(self, z_ref: float = 0.0, z_lo: float = -FLOAT_MAX, z_hi: float = FLOAT_MAX):
        self.z_ref, self.z_lo, self.z_hi = float(z_ref), float(z_lo), float(z_hi)
        self._n = -1
        self._cells = -1

    def _buffers(self, n: int, cells: int) -> None:
        if n != self._n:
            self._f = np.empty((4, n))  # x, y, z, a product
            self._i = np.empty((2, n), np.intp)  # the column, then the flat cell index
            self._ok = np.empty((2, n), np.bool_)
            self._n = n
        if cells != self._cells:
            self._out = np.empty((10, cells))
            self._cells = cells

    def __call__(self, points: F32, spec: GridSpec) -> np.ndarray:
        h, w = spec.shape
        res = spec.resolution_m
        n = points.shape[0]
        self._buffers(n, h * w)
        x, y, z, prod = self._f
        j, idx = self._i
        ok, test = self._ok
        np.subtract(points[:, 0], spec.origin_xy[0], out=x, dtype=np.float64)
        x *= 1.0 / res
        np.subtract(points[:, 1], spec.origin_xy[1], out=y, dtype=np.float64)
        y *= 1.0 / res
        np.copyto(z, points[:, 2])
        np.greater_equal(x, 0.0, out=ok)
        for a, op, bound in (
            (x, np.less, w),
            (y, np.greater_equal, 0.0),
            (y, np.less, h),
            (z, np.greater_equal, self.z_lo),
            (z, np.less_equal, self.z_hi),
        ):
            op(a, bound, out=test)
            ok &= test
        if not ok.all():
            x, y, z, j, idx, prod = x[ok], y[ok], z[ok], j[ok], idx[ok], prod[ok]
        z -= self.z_ref
        np.copyto(j, x, casting="unsafe")  # truncation: floor, x >= 0
        np.copyto(idx, y, casting="unsafe")
        x -= j
        x -= 0.5
        x *= res
        y -= idx
        y -= 0.5
        y *= res
        idx *= w
        idx += j
        cells = h * w
        out = self._out
        out[0] = np.bincount(idx, minlength=cells)
        for m, wt in enumerate((x, y, z), start=1):
            out[m] = np.bincount(idx, wt, cells)
        for m, (a, b) in enumerate(((x, x), (x, y), (x, z), (y, y), (y, z), (z, z)), start=4):
            np.multiply(a, b, out=prod)
            out[m] = np.bincount(idx, prod, cells)
        return out


def time_alternately(fns: dict[str, Callable[[], object]], runs: int) -> dict[str, list[float]]:
    """Wall-clock seconds of `runs` calls of each of `fns`, one call of each in turn (after one
    untimed call of each), so that a machine whose load changes slows them alike."""
    for fn in fns.values():
        fn()
    out: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[name].append(time.perf_counter() - t0)
    return out


def run(points: int = 1_000_000, runs: int = 5, seed: int = 0) -> MappingBenchResult:
    """Insert `points` terrain points into the default map `runs` times; time layers too."""
    config = GridMapConfig()
    rng = np.random.default_rng(seed)
    half = config.size_m / 2 - 1e-3
    terrain = DemoTerrain(seed)
    # Points of a rolling terrain in random order: the cache-unfriendly case.
    pts = sample_surface(terrain, points, (-half, half, -half, half), rng, 0.01)
    centre = (0.0, 0.0, float(terrain(np.array([0.0]), np.array([0.0]))[0]) + 0.6)

    gmap = GridMap(config)
    with_origin = GridMap(config)
    spec = gmap.spec
    z_lo, z_hi = -config.z_below_robot_m, config.z_above_robot_m  # the maps' band (robot z 0)
    lean = LeanReference(0.0, z_lo, z_hi)
    rays0 = with_origin.rays_walked
    timed = time_alternately(
        {
            "insert": lambda: gmap.insert(pts),
            "origin": lambda: with_origin.insert(pts, origin=centre),
            "reference": lambda: bincount_reference(pts, spec),
            "lean": lambda: lean(pts, spec),
        },
        runs,
    )
    origin_rays = (with_origin.rays_walked - rays0) // (runs + 1)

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
    rate = {name: points / float(np.median(s)) for name, s in timed.items()}
    return MappingBenchResult(
        points=points,
        runs=runs,
        map_cells=config.cells**2,
        points_per_s=rate["insert"],
        reference_points_per_s=rate["reference"],
        ratio=rate["insert"] / rate["reference"],
        lean_reference_points_per_s=rate["lean"],
        lean_ratio=rate["insert"] / rate["lean"],
        origin_points_per_s=rate["origin"],
        origin_lean_ratio=rate["origin"] / rate["lean"],
        origin_rays=int(origin_rays),
        layers_ms=float(np.median(layers_s)) * 1e3,
        layers_threads=threads,
        layers_ms_1thread=float(np.median(layers_1)) * 1e3,
        scan_layers_ms=float(np.median(scan_s)) * 1e3,
        scan_points=int(np.median([len(sc) for sc in scans])),
        scan_insert_ms=float(np.median(insert_scan_s)) * 1e3,
        scan_insert_height_ms=float(np.median(insert_height_s)) * 1e3,
        cpu_count=os.cpu_count() or 1,
    )
