"""`GridMap.insert` against plain references: the per-cell moments, highest z, near returns,
scans and the drop counters of random clouds (non-finite points, points outside, heights out
of the band, clouds below and above `BUCKET_MIN_POINTS`, with and without the LiDAR's origin)
on a map that rolls between them, and the rays' passes against a plain cell-by-cell walk."""

from __future__ import annotations

import numpy as np
import pytest

from arte.core import GridSpec
from arte.mapping import GridMap, GridMapConfig
from arte.mapping import _kernels as k

CFG = GridMapConfig(size_m=4.0, resolution_m=0.05, z_below_robot_m=0.5, z_above_robot_m=1.0)
WORLD = 400
"""Cells a side of the reference's fixed world lattice, centred on the world's origin."""


class PlainMap:
    """The map's moments and returns' evidence the plain numpy way, on a fixed world lattice
    (cell (gy, gx) = lattice index + WORLD / 2); what leaves the map's window is forgotten."""

    def __init__(self) -> None:
        self.acc = np.zeros((WORLD, WORLD, k.N_MOMENTS))
        self.zmax = np.full((WORLD, WORLD), -np.inf, np.float32)
        self.near = np.zeros((WORLD, WORLD), np.float32)
        self.scans = np.zeros((WORLD, WORLD), np.float32)
        self.counts = {"inserted": 0, "nonfinite": 0, "outside": 0, "out_of_band": 0}

    @staticmethod
    def corner(spec: GridSpec) -> tuple[int, int]:
        """(gy, gx) of the map's logical cell (0, 0)."""
        res = spec.resolution_m
        ox, oy = spec.origin_xy
        return round(oy / res) + WORLD // 2, round(ox / res) + WORLD // 2

    def keep_window(self, spec: GridSpec) -> None:
        gy, gx = self.corner(spec)
        h, w = spec.shape
        outside = np.ones((WORLD, WORLD), bool)
        outside[gy : gy + h, gx : gx + w] = False
        self.acc[outside] = 0.0
        self.zmax[outside] = -np.inf
        self.near[outside] = 0.0
        self.scans[outside] = 0.0

    def insert(
        self,
        pts: np.ndarray,
        spec: GridSpec,
        z_ref: float,
        z_band: tuple[float, float],
        origin: tuple[float, float, float] | None,
    ) -> None:
        p = pts.astype(np.float64)
        h, w = spec.shape
        res = spec.resolution_m
        inv = 1.0 / res
        with np.errstate(invalid="ignore"):
            fx = (p[:, 0] - spec.origin_xy[0]) * inv
            fy = (p[:, 1] - spec.origin_xy[1]) * inv
            finite = np.isfinite(p).all(axis=1)
            band = finite & (p[:, 2] >= z_band[0]) & (p[:, 2] <= z_band[1])
            keep = band & (fx >= 0) & (fy >= 0) & (fx < w) & (fy < h)
        self.counts["nonfinite"] += int((~finite).sum())
        self.counts["out_of_band"] += int((finite & ~band).sum())
        self.counts["outside"] += int((band & ~keep).sum())
        self.counts["inserted"] += int(keep.sum())
        fx, fy, q = fx[keep], fy[keep], p[keep]
        j = np.floor(fx).astype(np.int64)
        i = np.floor(fy).astype(np.int64)
        dx = (fx - j - 0.5) * res
        dy = (fy - i - 0.5) * res
        dz = q[:, 2] - z_ref
        moments = np.stack(
            [np.ones_like(dx), dx, dy, dz, dx * dx, dx * dy, dx * dz, dy * dy, dy * dz, dz * dz],
            axis=1,
        )
        gy, gx = self.corner(spec)
        cell = (gy + i, gx + j)
        np.add.at(self.acc, cell, moments)  # in the cloud's order, as the map adds them
        np.maximum.at(self.zmax, cell, q[:, 2].astype(np.float32))
        if origin is None:
            near = np.ones(len(q), bool)
        else:
            e = q - np.asarray(origin)
            r = CFG.confirm_range_m
            near = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2] <= r * r
        np.add.at(self.near, (cell[0][near], cell[1][near]), np.float32(1.0))
        hit = np.zeros((WORLD, WORLD), bool)
        hit[cell] = True
        self.scans[hit] += 1.0

    def window(self, spec: GridSpec) -> dict[str, np.ndarray]:
        gy, gx = self.corner(spec)
        h, w = spec.shape
        win = (slice(gy, gy + h), slice(gx, gx + w))
        return {
            "acc": self.acc[win],
            "zmax": self.zmax[win],
            "near": self.near[win],
            "scans": self.scans[win],
        }


def _logical(gmap: GridMap) -> dict[str, np.ndarray]:
    """The map's stored moments and evidence in logical order (row = y, col = x)."""
    st = gmap.state_dict()
    r0, c0 = st["offset"]  # type: ignore[misc]

    def roll(a: object) -> np.ndarray:
        return np.roll(np.asarray(a), (-r0, -c0), axis=(0, 1))

    ev = np.asarray(st["evidence"])
    return {
        "acc": roll(st["acc"]),
        "zmax": roll(st["zmax"]),
        "near": roll(ev[k.EV_NEAR]),
        "scans": roll(ev[k.EV_SCANS]),
        "passes": roll(ev[k.EV_PASS]),
    }


def _cloud(rng: np.random.Generator, n: int, centre: tuple[float, float], z: float) -> np.ndarray:
    """n points over an area 1.5 times the map's (some outside), heights around `z` (some out
    of the band), 1 % with a NaN or an infinite coordinate."""
    half = 0.75 * CFG.size_m
    pts = np.empty((n, 3), np.float32)
    pts[:, 0] = rng.uniform(centre[0] - half, centre[0] + half, n)
    pts[:, 1] = rng.uniform(centre[1] - half, centre[1] + half, n)
    pts[:, 2] = rng.normal(z, 0.5, n)
    bad = rng.integers(0, n, n // 100)
    pts[bad, rng.integers(0, 3, len(bad))] = rng.choice([np.nan, np.inf, -np.inf], len(bad))
    return pts


@pytest.mark.parametrize("seed", range(4))
def test_insert_equals_a_plain_reference_on_a_rolling_map(seed: int) -> None:
    rng = np.random.default_rng(seed)
    gmap = GridMap(CFG, center_xy=(0.3, -0.2), robot_z=0.1, z_ref=0.05)
    ref = PlainMap()
    centre = (0.3, -0.2)
    for step in range(6):
        if step:  # a roll by a few cells (now and then more than the map)
            centre = (
                centre[0] + float(rng.normal(0.0, 5.0 if step == 3 else 0.6)),
                centre[1] + float(rng.normal(0.0, 0.6)),
            )
            gmap.move_to((*centre, float(rng.normal(0.1, 0.2))))
            ref.keep_window(gmap.spec)
        n = int(rng.choice([3000, k.BUCKET_MIN_POINTS + int(rng.integers(0, 9000))]))
        pts = _cloud(rng, n, centre, gmap.robot_z)
        origin = None if rng.random() < 0.3 else (centre[0], centre[1], gmap.robot_z + 0.6)
        rz = gmap.robot_z
        gmap.insert(pts, origin=origin)
        ref.insert(pts, gmap.spec, 0.05, (rz - 0.5, rz + 1.0), origin)
        ours, theirs = _logical(gmap), ref.window(gmap.spec)
        np.testing.assert_allclose(ours["acc"], theirs["acc"], rtol=1e-12, atol=1e-12)
        for name in ("zmax", "near", "scans"):
            np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)
        st = gmap.stats
        got = {c: getattr(st, c) for c in ref.counts}
        assert got == ref.counts
    assert min(ref.counts.values()) > 0  # every kind of drop happened
    assert np.all(_logical(gmap)["acc"][..., 0] == np.rint(_logical(gmap)["acc"][..., 0]))


def test_the_moments_are_the_references_to_the_bit() -> None:
    """One large and one small cloud on an empty map: the same float64 expressions, added in
    the cloud's order, give the same bits (the tolerance above is a margin, not a need)."""
    rng = np.random.default_rng(11)
    for n in (5000, k.BUCKET_MIN_POINTS + 123):
        gmap = GridMap(CFG, robot_z=0.0)
        gmap.move_to((0.77, -1.31))  # a rolled storage
        ref = PlainMap()
        pts = _cloud(rng, n, (0.77, -1.31), 0.0)
        gmap.insert(pts, origin=(0.5, -1.0, 0.6))
        ref.insert(pts, gmap.spec, 0.0, (-0.5, 1.0), (0.5, -1.0, 0.6))
        ours, theirs = _logical(gmap), ref.window(gmap.spec)
        for name in theirs:
            np.testing.assert_array_equal(ours[name], theirs[name], err_msg=f"{n}: {name}")


def test_band_division_is_exact() -> None:
    """`_divisor`'s multiply and shift equal the integer division for every cell code."""
    rng = np.random.default_rng(0)
    for d, n in [(1, 9), (3, 10), (12, 3698**2), (4 * 3698, 3698**2), (1600, 160000)]:
        m, s = k._divisor(d, n)
        c = np.unique(np.concatenate([np.arange(min(n, 5000)), rng.integers(0, n, 5000), [n - 1]]))
        got = (c.astype(np.uint64) * np.uint64(m)) >> np.uint64(s)
        np.testing.assert_array_equal(got, c // d)


def _plain_rays(
    pts: np.ndarray,
    spec: GridSpec,
    z_band: tuple[float, float],
    sensor: tuple[float, float, float],
    zmax_logical: np.ndarray,
) -> np.ndarray:
    """The free-space passes of one scan in logical order, the plain way: each traced ray's
    logical cells one by one (a 2-D DDA), bounds checked at every step."""
    cfg = CFG
    h, w = spec.shape
    inv = 1.0 / spec.resolution_m
    ox, oy = spec.origin_xy
    sx, sy, sz = sensor
    ax, ay = (sx - ox) * inv, (sy - oy) * inv
    passes = np.zeros((h, w), np.float32)
    kept = 0
    for x, y, z in pts.astype(np.float64):
        if not np.isfinite((x, y, z)).all() or not z_band[0] <= z <= z_band[1]:
            continue
        fx, fy = (x - ox) * inv, (y - oy) * inv
        if not (0.0 <= fx < w and 0.0 <= fy < h):
            continue
        kept += 1
        length = np.hypot(x - sx, y - sy)
        if (kept - 1) % cfg.ray_stride or length <= cfg.ray_end_skip_m:
            continue
        dx, dy, ez = fx - ax, fy - ay, z - sz
        t0, t1 = 0.0, 1.0 - cfg.ray_end_skip_m / length
        for a, d, n in ((ax, dx, w), (ay, dy, h)):
            if d != 0.0:
                ta, tb = sorted(((0.0 - a) / d, (n - a) / d))
                t0, t1 = max(t0, ta), min(t1, tb)
            elif not 0.0 <= a < n:
                t1 = -1.0
        if t0 >= t1:
            continue
        j = min(max(int(np.floor(ax + t0 * dx)), 0), w - 1)
        i = min(max(int(np.floor(ay + t0 * dy)), 0), h - 1)
        sj, si = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
        tmx = ((j + 1 if dx > 0 else j) - ax) / dx if dx != 0.0 else np.inf
        tmy = ((i + 1 if dy > 0 else i) - ay) / dy if dy != 0.0 else np.inf
        tdx = abs(1.0 / dx) if dx != 0.0 else np.inf
        tdy = abs(1.0 / dy) if dy != 0.0 else np.inf
        t = t0
        while t < t1 and 0 <= i < h and 0 <= j < w:
            tn = min(tmx, tmy, t1)
            top = max(sz + t * ez, sz + tn * ez)
            if float(zmax_logical[i, j]) >= top + cfg.ray_top_margin_m:
                passes[i, j] += cfg.ray_stride
            if tmx < tmy:
                j, t, tmx = j + sj, tmx, tmx + tdx
            else:
                i, t, tmy = i + si, tmy, tmy + tdy
    return passes


@pytest.mark.parametrize("seed", range(3))
def test_the_rays_passes_equal_a_plain_walk(seed: int) -> None:
    """The free-space evidence of scans from inside and outside a rolled map, over the
    returns of the scans before: each pass as a plain cell-by-cell walk finds it."""
    rng = np.random.default_rng(seed)
    gmap = GridMap(CFG, robot_z=0.0)
    gmap.move_to((1.13, -0.61))
    passes = np.zeros(gmap.spec.shape, np.float32)
    for sensor in ((1.0, -0.5, 0.6), (0.2, 0.9, 0.4), (4.5, -0.3, 0.8), (1.3, -0.7, -0.2)):
        pts = _cloud(rng, 2500, (1.13, -0.61), 0.0)
        gmap.insert(pts, origin=sensor)
        ours = _logical(gmap)
        passes += _plain_rays(pts, gmap.spec, (-0.5, 1.0), sensor, ours["zmax"])
        np.testing.assert_array_equal(ours["passes"], passes)
    assert passes.sum() > 0
