"""Numba kernels of the grid map: point insertion and layer computation.

Storage is a circular buffer: logical cell (i, j) lives at storage ((i + r0) % H, (j + c0) % W).
Each cell holds 10 float64 moments of its points, x and y relative to the cell centre and z
relative to the map's reference height, which keeps them exact when the map rolls:

    0 n   1 sx  2 sy  3 sz  4 sxx  5 sxy  6 sxz  7 syy  8 syz  9 szz
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np

if "NUMBA_THREADING_LAYER" not in os.environ:
    # numba's default OpenMP layer shares libgomp with torch and resets torch's thread count
    # (torch.set_num_threads(1) silently becomes 2 after the first parallel kernel); the
    # workqueue layer keeps the two apart.
    numba.config.THREADING_LAYER = "workqueue"  # type: ignore[attr-defined]

N_MOMENTS = 10

COLLINEAR_RATIO = 1e-3
"""Points whose second principal spread is below this fraction of the first (a single scan line
crossing a neighbourhood) define no plane: their slope is NaN."""

# Counter slots of the insertion statistics, in the order the kernel writes them.
STAT_INSERTED, STAT_NONFINITE, STAT_OUTSIDE, STAT_OUT_OF_BAND = 0, 1, 2, 3


BUCKET_MIN_POINTS = 32_768
"""Clouds of at least this many points are inserted in bands of storage rows (`insert_points`):
a large cloud in arbitrary order (a merged cloud, a bag's map) would otherwise miss the cache
on every point, where one scan (a LiDAR ring, ~10^4 points in sweep order) does not."""

SCRATCH_PER_POINT = 5
"""int32 words of scratch a point of a bucketed insert takes: its cell word, then the sorted
copy (x, y, z and the cell word). `GridMap` keeps it between inserts: allocated at each insert,
its pages were faulted in afresh whenever large arrays had been freed in between (in `arte bench
mapping`, after the float64 reference: 4,570 faults a call, 30 against 47 M points/s)."""

NEAR_BIT = np.int32(1 << 30)
"""Set in a sorted point's cell word (`_insert_banded`) when it counts as a near return: cells
are below 2^30 (a map of 2^30 cells would need 400 GiB), so the flag and the cell share it."""
CELL_MASK = np.int32((1 << 30) - 1)

BAND_ROWS = 4
"""Storage rows per band of the bucketed insert: 4 rows of a 400-cell-wide map are 125 KiB of
moments (with their highest z, near returns, scans and last scan ids, 155 KiB), which stay in a
core's L2 cache (512 KiB on the project's machines) while their points are accumulated; 8 rows
measured 6 % slower, 16 rows 15 %."""


@numba.njit(cache=True, nogil=True, inline="always")
def _point_cell(
    x: float, y: float, z: float, ox: float, oy: float, inv: float, z_lo: float, z_hi: float,
    h: np.int32, w: np.int32, r0: np.int32, c0: np.int32,
) -> np.int32:  # fmt: skip
    """Flat storage cell (si * W + sj) of a point, or -1 not finite, -2 out of [z_lo, z_hi],
    -3 outside the grid (tested in that order). Selects, no branches, and int32 arithmetic
    (cells < 2^31), so that a loop of it vectorises; the conversions of a dropped point's
    coordinates are not used."""
    fx = (x - ox) * inv
    fy = (y - oy) * inv
    finite = (abs(x) < math.inf) & (abs(y) < math.inf) & (abs(z) < math.inf)
    in_band = (z >= z_lo) & (z <= z_hi)
    inside = (fx >= 0.0) & (fy >= 0.0) & (fx < np.float64(w)) & (fy < np.float64(h))
    si = np.int32(fy if inside else 0.0) + r0
    si = si - h if si >= h else si
    sj = np.int32(fx if inside else 0.0) + c0
    sj = sj - w if sj >= w else sj
    code = si * w + sj if inside else np.int32(-3)
    code = code if in_band else np.int32(-2)
    return code if finite else np.int32(-1)


@numba.njit(cache=True, nogil=True, fastmath=False)
def insert_points(
    pts: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    z_ref: float,
    z_lo: float,
    z_hi: float,
    r0: int,
    c0: int,
    acc: np.ndarray,
    zmax: np.ndarray,
    dirty: np.ndarray,
    stats: np.ndarray,
    returns: bool,
    sensor: np.ndarray,
    has_sensor: bool,
    confirm_range: float,
    scan_id: int,
    ev: np.ndarray,
    last: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """Accumulate (N, 3) float32 world points (C-contiguous) into `acc` (H, W, 10) and `zmax`
    (H, W).

    Points that are not finite, fall outside the grid, or have z outside [z_lo, z_hi] are counted
    in `stats` and skipped. `ox, oy` is the logical origin, `r0, c0` the storage offset. Every
    storage cell that receives a point is flagged in `dirty` (H, W) uint8 for `update_layers`.

    With `returns` (the constraint evidence, scan `scan_id`), each kept point's cell also counts
    one near return in `ev` if the point lies within `confirm_range` of `sensor` (every return
    does when `has_sensor` is False: its range is unknown), and the scan once (`last` holds the
    id of the last scan counted); `walk_rays` adds the rays' passes.

    A cloud of fewer than `BUCKET_MIN_POINTS` points is accumulated in one pass, in its order;
    a larger one band by band (`_insert_banded`), in `scratch` (int32, at least
    `SCRATCH_PER_POINT` N, else it allocates its own). Either way each cell adds its points in
    the cloud's order, so the two give the same moments to the bit. The arrays are indexed
    flat (a C-contiguous (N, 3) array as 3N floats): the strides are constants, which lets the
    classification vectorise.
    """
    n = pts.shape[0]
    if n >= BUCKET_MIN_POINTS:
        _insert_banded(
            pts, ox, oy, res, z_ref, z_lo, z_hi, r0, c0, acc, zmax, dirty, stats, returns,
            sensor, has_sensor, confirm_range, scan_id, ev, last, scratch,
        )  # fmt: skip
        return
    h, w = zmax.shape
    h32, w32, r32, c32 = np.int32(h), np.int32(w), np.int32(r0), np.int32(c0)
    inv = 1.0 / res
    r2 = confirm_range * confirm_range
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    p = pts.reshape(-1)
    accf = acc.reshape(-1)
    zf = zmax.reshape(-1)
    df = dirty.reshape(-1)
    near = ev[EV_NEAR].reshape(-1)
    scans = ev[EV_SCANS].reshape(-1)
    lastf = last.reshape(-1)
    n_in = 0
    n_nan = 0
    n_band = 0
    n_out = 0
    for k in range(n):
        x = np.float64(p[3 * k])
        y = np.float64(p[3 * k + 1])
        z = np.float64(p[3 * k + 2])
        c = _point_cell(x, y, z, ox, oy, inv, z_lo, z_hi, h32, w32, r32, c32)
        if c < 0:
            if c == -1:
                n_nan += 1
            elif c == -2:
                n_band += 1
            else:
                n_out += 1
            continue
        n_in += 1
        fx = (x - ox) * inv
        fy = (y - oy) * inv
        dx = (fx - int(fx) - 0.5) * res
        dy = (fy - int(fy) - 0.5) * res
        dz = z - z_ref
        q = np.intp(c) * N_MOMENTS
        accf[q] += 1.0
        accf[q + 1] += dx
        accf[q + 2] += dy
        accf[q + 3] += dz
        accf[q + 4] += dx * dx
        accf[q + 5] += dx * dy
        accf[q + 6] += dx * dz
        accf[q + 7] += dy * dy
        accf[q + 8] += dy * dz
        accf[q + 9] += dz * dz
        zv = np.float32(z)
        if zv > zf[c]:
            zf[c] = zv
        df[c] = 1
        if returns:  # the constraint evidence's near returns and scans
            ex = x - sx
            ey = y - sy
            ez = z - sz
            if not has_sensor or ex * ex + ey * ey + ez * ez <= r2:
                near[c] += 1.0
            if lastf[c] != scan_id:
                lastf[c] = scan_id
                scans[c] += 1.0
    stats[STAT_INSERTED] += n_in
    stats[STAT_NONFINITE] += n_nan
    stats[STAT_OUTSIDE] += n_out
    stats[STAT_OUT_OF_BAND] += n_band


@numba.njit(cache=True, nogil=True)
def _divisor(d: int, n: int) -> tuple[np.uint64, np.uint64]:
    """(m, s) with (c * m) >> s == c // d for every 0 <= c < n (n < 2^31, d >= 1): a division
    by a divisor known only at run time as a multiply and a shift. With m = 2^s // d + 1 the
    error of c * m / 2^s is below c / 2^s, under 1 / d when 2^s > n * d; then c * m < 2^64."""
    s = 1
    while (1 << s) <= n * d:
        s += 1
    return np.uint64((1 << s) // d + 1), np.uint64(s)


@numba.njit(cache=True, nogil=True, fastmath=False)
def _insert_banded(
    pts: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    z_ref: float,
    z_lo: float,
    z_hi: float,
    r0: int,
    c0: int,
    acc: np.ndarray,
    zmax: np.ndarray,
    dirty: np.ndarray,
    stats: np.ndarray,
    returns: bool,
    sensor: np.ndarray,
    has_sensor: bool,
    confirm_range: float,
    scan_id: int,
    ev: np.ndarray,
    last: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """`insert_points` of a large cloud, in three streaming passes, so that the cells a point
    adds to are in L2 rather than in memory:

    1. each point's flat storage cell (or why it is dropped) and whether it is a near return
       (`NEAR_BIT`), in a loop that vectorises (2.6 ms for 1 M points, 15 ms in blocks of
       512, which LLVM leaves scalar), then the points per band of `BAND_ROWS` storage rows;
    2. a stable counting sort of the kept points by band, each as four words: x, y, z
       (float32) and its cell word (int32);
    3. band by band, the moments, highest z and near returns (the flag added, 0 or 1: no
       branch on the range) added point by point in the cloud's order (the same bits as one
       pass), with unsigned indices (no negative-index fix-ups); the band's cells that
       received a point are noted in a mask of the band's size (L1), and only they are
       flagged dirty and counted as scanned once the band is done, instead of a read of
       `last` per point.
    """
    h, w = zmax.shape
    h32, w32, r32, c32 = np.int32(h), np.int32(w), np.int32(r0), np.int32(c0)
    n = pts.shape[0]
    inv = 1.0 / res
    r2 = confirm_range * confirm_range
    band_cells = BAND_ROWS * w
    n_bands = (h + BAND_ROWS - 1) // BAND_ROWS
    bm, bs = _divisor(band_cells, h * w)
    words = SCRATCH_PER_POINT * n
    buf = scratch if scratch.shape[0] >= words else np.empty(words, np.int32)
    cells = buf[:n]
    p = pts.reshape(-1)
    starts = np.zeros(n_bands + 1, np.int64)
    n_nan = 0
    n_band = 0
    n_out = 0
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    all_near = returns and not has_sensor
    by_range = returns and has_sensor
    for k in range(n):  # one loop over the whole cloud: in blocks it does not vectorise
        x = np.float64(p[3 * k])
        y = np.float64(p[3 * k + 1])
        z = np.float64(p[3 * k + 2])
        c = _point_cell(x, y, z, ox, oy, inv, z_lo, z_hi, h32, w32, r32, c32)
        ex = x - sx
        ey = y - sy
        ez = z - sz
        near_k = all_near | (by_range & (ex * ex + ey * ey + ez * ez <= r2))
        cells[k] = c + NEAR_BIT if (c >= 0) & near_k else c
    for k in range(n):
        c = cells[k]
        if c >= 0:
            starts[np.intp((np.uint64(c & CELL_MASK) * bm) >> bs) + 1] += 1
        elif c == -1:
            n_nan += 1
        elif c == -2:
            n_band += 1
        else:
            n_out += 1
    for b in range(n_bands):
        starts[b + 1] += starts[b]
    n_in = starts[n_bands]
    stats[STAT_INSERTED] += n_in
    stats[STAT_NONFINITE] += n_nan
    stats[STAT_OUTSIDE] += n_out
    stats[STAT_OUT_OF_BAND] += n_band
    fill = starts[:-1].copy()
    rec = buf[n : n + 4 * n_in]  # 4 words a point: x, y, z (float32), the cell (int32)
    recf = rec.view(np.float32)
    for k in range(n):
        c = cells[k]
        if c >= 0:
            band = np.intp((np.uint64(c & CELL_MASK) * bm) >> bs)
            m = fill[band]
            fill[band] = m + 1
            recf[4 * m] = p[3 * k]
            recf[4 * m + 1] = p[3 * k + 1]
            recf[4 * m + 2] = p[3 * k + 2]
            rec[4 * m + 3] = c
    accf = acc.reshape(-1)
    zf = zmax.reshape(-1)
    df = dirty.reshape(-1)
    near = ev[EV_NEAR].reshape(-1)
    scans = ev[EV_SCANS].reshape(-1)
    lastf = last.reshape(-1)
    touched = np.zeros(band_cells, np.uint8)
    for b in range(n_bands):
        m0 = starts[b]
        m1 = starts[b + 1]
        if m0 == m1:
            continue
        base = b * band_cells
        ubase = np.uint64(base)
        for m in range(np.uint64(m0), np.uint64(m1)):
            m4 = np.uint64(4) * m
            code = rec[m4 + np.uint64(3)]
            cu = np.uint64(code & CELL_MASK)
            x = np.float64(recf[m4])
            y = np.float64(recf[m4 + np.uint64(1)])
            z = np.float64(recf[m4 + np.uint64(2)])
            fx = (x - ox) * inv
            fy = (y - oy) * inv
            dx = (fx - int(fx) - 0.5) * res
            dy = (fy - int(fy) - 0.5) * res
            dz = z - z_ref
            q = cu * np.uint64(N_MOMENTS)
            accf[q] += 1.0
            accf[q + np.uint64(1)] += dx
            accf[q + np.uint64(2)] += dy
            accf[q + np.uint64(3)] += dz
            accf[q + np.uint64(4)] += dx * dx
            accf[q + np.uint64(5)] += dx * dy
            accf[q + np.uint64(6)] += dx * dz
            accf[q + np.uint64(7)] += dy * dy
            accf[q + np.uint64(8)] += dy * dz
            accf[q + np.uint64(9)] += dz * dz
            zv = np.float32(z)
            if zv > zf[cu]:
                zf[cu] = zv
            touched[cu - ubase] = 1
            if returns:
                near[cu] += np.float32(code >> 30)
        for t in range(min(band_cells, h * w - base)):
            if touched[t] == 0:
                continue
            touched[t] = 0
            c = base + t
            df[c] = 1
            if returns and lastf[c] != scan_id:
                lastf[c] = scan_id
                scans[c] += 1.0


MIN_SPREAD_M2 = 1e-8
"""Neighbourhoods whose total variance is below this (a spread of 0.1 mm: one point, or the same
point repeated) define no plane. Rounding leaves about 1e-13 m^2 in the moments of a 20 m map,
which the trace normalisation would otherwise blow up into an arbitrary normal."""

NEWTON_ITERATIONS = 10
"""Fixed Newton steps for the smallest eigenvalue (no data-dependent exit, so the row loop
vectorises). Six already reach 1e-4 degrees wherever l_min < l_mid / 2; the rest guard nearly
isotropic neighbourhoods (bushes), whose normal is poorly defined anyway."""

# atan(t) on [0, 1], minimax polynomial in t^2 (|error| < 1e-5 rad).
_AT1, _AT3, _AT5, _AT7, _AT9, _AT11 = (
    0.99997726,
    -0.33262347,
    0.19354346,
    -0.11643287,
    0.05265332,
    -0.01172120,
)


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp"})
def slope_from_covariance(
    a00: np.ndarray,
    a01: np.ndarray,
    a02: np.ndarray,
    a11: np.ndarray,
    a12: np.ndarray,
    a22: np.ndarray,
    out: np.ndarray,
) -> None:
    """out[j] = angle (rad) between vertical and the PCA normal of covariance j; NaN if none.

    The normal is the eigenvector of the smallest eigenvalue. That eigenvalue comes from Newton's
    method on the characteristic polynomial p(l) = det(A - l I) of the trace-normalised matrix,
    from l = 0: for a positive semi-definite A, p is convex and decreasing on [0, l_min], so the
    iteration rises monotonically to l_min without overshoot. The eigenvector is the largest
    cross product of two rows of (A - l_min I) and the angle atan(|horizontal| / |vertical|)
    by a polynomial. The loop is branch-free (selects only) so LLVM vectorises it: about 4x
    faster than the trigonometric closed form with acos. NaN where the points define no plane:
    none, one point (total variance below MIN_SPREAD_M2), or nearly collinear (l_mid <
    COLLINEAR_RATIO * l_max: one scan line).
    """
    for j in range(out.shape[0]):
        x00 = a00[j]
        x01 = a01[j]
        x02 = a02[j]
        x11 = a11[j]
        x12 = a12[j]
        x22 = a22[j]
        tr = x00 + x11 + x22
        sc = 1.0 / tr if tr > 0.0 else 0.0
        x00 *= sc
        x01 *= sc
        x02 *= sc
        x11 *= sc
        x12 *= sc
        x22 *= sc
        c2 = x00 * x11 - x01 * x01 + x00 * x22 - x02 * x02 + x11 * x22 - x12 * x12
        det = (
            x00 * (x11 * x22 - x12 * x12)
            - x01 * (x01 * x22 - x12 * x02)
            + x02 * (x01 * x12 - x11 * x02)
        )
        lam = 0.0
        for _ in range(NEWTON_ITERATIONS):
            pv = ((1.0 - lam) * lam - c2) * lam + det
            dp = (2.0 - 3.0 * lam) * lam - c2
            dp = dp if dp < -1e-30 else -1e-30
            lam = lam - pv / dp
            # l_min of a trace-normalised PSD matrix lies in [0, 1/3]; rounding in a degenerate
            # neighbourhood (duplicate or collinear points: c2 ~ det ~ 0) would otherwise send
            # the step far outside and make a line look like a plane.
            lam = lam if lam > 0.0 else 0.0
            lam = lam if lam < 1.0 / 3.0 else 1.0 / 3.0
        s23 = 1.0 - lam  # l_mid + l_max
        p23 = c2 - lam * s23  # l_mid * l_max
        disc = s23 * s23 - 4.0 * p23
        disc = disc if disc > 0.0 else 0.0
        l_mid = 0.5 * (s23 - math.sqrt(disc))
        l_max = s23 - l_mid
        r0x = x00 - lam
        r1y = x11 - lam
        r2z = x22 - lam
        # Cross products of the row pairs (0, 1), (0, 2), (1, 2) of A - lam I.
        c1x = x01 * x12 - x02 * r1y
        c1y = x02 * x01 - r0x * x12
        c1z = r0x * r1y - x01 * x01
        c2x = x01 * r2z - x02 * x12
        c2y = x02 * x02 - r0x * r2z
        c2z = r0x * x12 - x01 * x02
        c3x = r1y * r2z - x12 * x12
        c3y = x12 * x02 - x01 * r2z
        c3z = x01 * x12 - r1y * x02
        h1 = c1x * c1x + c1y * c1y
        h2 = c2x * c2x + c2y * c2y
        h3 = c3x * c3x + c3y * c3y
        n1 = h1 + c1z * c1z
        n2 = h2 + c2z * c2z
        n3 = h3 + c3z * c3z
        first = n1 >= n2
        vz = c1z if first else c2z
        hz = h1 if first else h2
        nn = n1 if first else n2
        third = n3 > nn
        vz = c3z if third else vz
        hz = h3 if third else hz
        nn = n3 if third else nn
        hh = math.sqrt(hz)
        az = abs(vz)
        steep = hh > az
        num = az if steep else hh
        den = hh if steep else az
        t = num / den if den > 0.0 else 0.0
        t2 = t * t
        at = t * (_AT1 + t2 * (_AT3 + t2 * (_AT5 + t2 * (_AT7 + t2 * (_AT9 + t2 * _AT11)))))
        ang = (0.5 * math.pi - at) if steep else at
        bad = (tr <= MIN_SPREAD_M2) | (l_mid <= COLLINEAR_RATIO * l_max) | (nn <= 0.0)
        out[j] = math.nan if bad else ang


@numba.njit(cache=True, nogil=True, inline="always")
def _cell_layers(
    a: np.ndarray,
    zmax_v: float,
    z_ref: float,
    i: int,
    j: int,
    elevation: np.ndarray,
    roughness: np.ndarray,
    count: np.ndarray,
    max_height: np.ndarray,
) -> None:
    """The per-cell layers of moments `a` into cell (i, j): mean z, std of z, highest z and
    the count; NaN (count 0) for a cell without points."""
    n = a[0]
    if n <= 0.0:
        elevation[i, j] = np.nan
        roughness[i, j] = np.nan
        max_height[i, j] = np.nan
        count[i, j] = 0.0
        return
    mz = a[3] / n
    elevation[i, j] = np.float32(mz + z_ref)
    var = a[9] / n - mz * mz
    roughness[i, j] = np.float32(math.sqrt(var) if var > 0.0 else 0.0)
    max_height[i, j] = zmax_v
    count[i, j] = np.float32(n)


@numba.njit(cache=True, nogil=True)
def _row_moments(
    acc: np.ndarray,
    zmax: np.ndarray,
    i: int,
    r0: int,
    c0: int,
    res: float,
    z_ref: float,
    elevation: np.ndarray,
    roughness: np.ndarray,
    count: np.ndarray,
    max_height: np.ndarray,
    g: np.ndarray,
    write_layers: bool,
) -> None:
    """Moments of logical row i in one map-wide frame into g (10, W), and, when `write_layers`,
    its per-cell layers (a neighbour row of another band leaves them to that band)."""
    h, w = zmax.shape
    si = i + r0
    if si >= h:
        si -= h
    cy = (i + 0.5) * res
    for j in range(w):
        sj = j + c0
        if sj >= w:
            sj -= w
        a = acc[si, sj]
        n = a[0]
        if write_layers:
            _cell_layers(a, zmax[si, sj], z_ref, i, j, elevation, roughness, count, max_height)
        if n <= 0.0:
            for m in range(N_MOMENTS):
                g[m, j] = 0.0
            continue
        cx = (j + 0.5) * res
        g[0, j] = n
        g[1, j] = a[1] + n * cx
        g[2, j] = a[2] + n * cy
        g[3, j] = a[3]
        g[4, j] = a[4] + 2.0 * cx * a[1] + n * cx * cx
        g[5, j] = a[5] + cx * a[2] + cy * a[1] + n * cx * cy
        g[6, j] = a[6] + cx * a[3]
        g[7, j] = a[7] + 2.0 * cy * a[2] + n * cy * cy
        g[8, j] = a[8] + cy * a[3]
        g[9, j] = a[9]


@numba.njit(cache=True, nogil=True)
def _box3(g: np.ndarray, out: np.ndarray) -> None:
    """out[:, j] = g[:, j-1] + g[:, j] + g[:, j+1] along the row (missing edge neighbours: 0)."""
    w = g.shape[1]
    for m in range(N_MOMENTS):
        gm = g[m]
        om = out[m]
        om[0] = gm[0] + (gm[1] if w > 1 else 0.0)
        for j in range(1, w - 1):
            om[j] = gm[j - 1] + gm[j] + gm[j + 1]
        if w > 1:
            om[w - 1] = gm[w - 2] + gm[w - 1]


@numba.njit(cache=True, nogil=True, fastmath={"contract"})
def _row_covariance(
    up: np.ndarray,
    mid: np.ndarray,
    dn: np.ndarray,
    fu: float,
    fd: float,
    min_points: int,
    count_row: np.ndarray,
    cov: np.ndarray,
    idx: np.ndarray,
) -> int:
    """Covariances of the 3 x 3 neighbourhoods of a row's observed cells, compacted.

    Only cells with points of their own and at least `min_points` in the neighbourhood are
    kept: their covariances go to cov[:, 0:m] and their columns to idx[0:m]; returns m. (A LiDAR
    map is mostly unobserved, so the eigen solve runs on a fraction of the row.)
    """
    w = count_row.shape[0]
    m = 0
    for j in range(w):
        if count_row[j] <= 0.0:
            continue
        n = fu * up[0, j] + mid[0, j] + fd * dn[0, j]
        if n < min_points:
            continue
        inv = 1.0 / n
        mx = (fu * up[1, j] + mid[1, j] + fd * dn[1, j]) * inv
        my = (fu * up[2, j] + mid[2, j] + fd * dn[2, j]) * inv
        mz = (fu * up[3, j] + mid[3, j] + fd * dn[3, j]) * inv
        cov[0, m] = (fu * up[4, j] + mid[4, j] + fd * dn[4, j]) * inv - mx * mx
        cov[1, m] = (fu * up[5, j] + mid[5, j] + fd * dn[5, j]) * inv - mx * my
        cov[2, m] = (fu * up[6, j] + mid[6, j] + fd * dn[6, j]) * inv - mx * mz
        cov[3, m] = (fu * up[7, j] + mid[7, j] + fd * dn[7, j]) * inv - my * my
        cov[4, m] = (fu * up[8, j] + mid[8, j] + fd * dn[8, j]) * inv - my * mz
        cov[5, m] = (fu * up[9, j] + mid[9, j] + fd * dn[9, j]) * inv - mz * mz
        idx[m] = j
        m += 1
    return m


@numba.njit(cache=True, nogil=True, parallel=True)
def compute_layers(
    acc: np.ndarray,
    zmax: np.ndarray,
    r0: int,
    c0: int,
    res: float,
    z_ref: float,
    min_points_slope: int,
    elevation: np.ndarray,
    roughness: np.ndarray,
    slope: np.ndarray,
    count: np.ndarray,
    max_height: np.ndarray,
    blocks: int,
) -> None:
    """Fill the (H, W) float32 layers in logical order from the moments.

    elevation: mean z; roughness: std of z in the cell; count: points; max_height: max z;
    slope: angle (rad) between vertical and the PCA normal of the points of the cell and its 8
    neighbours (NaN where fewer than `min_points_slope` points or degenerate). NaN = no data.

    Rows are split into `blocks` bands computed in parallel; each band keeps the row-box-summed
    moments of three consecutive rows in a small ring (cache resident, structure of arrays so
    the row loops vectorise); nothing of the map's size is allocated.
    """
    h, w = zmax.shape
    band = (h + blocks - 1) // blocks
    for b in numba.prange(blocks):
        b0 = b * band
        b1 = min(h, b0 + band)
        if b0 >= b1:
            continue
        g = np.zeros((N_MOMENTS, w), dtype=np.float64)
        ring = np.zeros((3, N_MOMENTS, w), dtype=np.float64)
        cov = np.zeros((6, w), dtype=np.float64)
        idx = np.zeros(w, dtype=np.int64)
        srow = np.empty(w, dtype=np.float64)
        lo = max(0, b0 - 1)
        hi = min(h, b1 + 1)
        # Prime the ring with rows lo and lo + 1 (lo < b0 is a neighbour from the band above).
        for r in range(lo, min(lo + 2, hi)):
            _row_moments(
                acc,
                zmax,
                r,
                r0,
                c0,
                res,
                z_ref,
                elevation,
                roughness,
                count,
                max_height,
                g,
                b0 <= r < b1,
            )
            _box3(g, ring[r % 3])
        for i in range(b0, b1):
            nxt = i + 1
            if lo + 2 <= nxt < hi:
                _row_moments(
                    acc,
                    zmax,
                    nxt,
                    r0,
                    c0,
                    res,
                    z_ref,
                    elevation,
                    roughness,
                    count,
                    max_height,
                    g,
                    nxt < b1,
                )
                _box3(g, ring[nxt % 3])
            fu = 1.0 if i > 0 else 0.0
            fd = 1.0 if i + 1 < h else 0.0
            m = _row_covariance(
                ring[(i - 1) % 3],
                ring[i % 3],
                ring[(i + 1) % 3],
                fu,
                fd,
                min_points_slope,
                count[i],
                cov,
                idx,
            )
            for j in range(w):
                slope[i, j] = np.nan
            if m > 0:
                slope_from_covariance(
                    cov[0, :m],
                    cov[1, :m],
                    cov[2, :m],
                    cov[3, :m],
                    cov[4, :m],
                    cov[5, :m],
                    srow[:m],
                )
                for q in range(m):
                    slope[i, idx[q]] = np.float32(srow[q])


@numba.njit(cache=True, nogil=True)
def clear_rows(acc: np.ndarray, zmax: np.ndarray, dirty: np.ndarray, rows: np.ndarray) -> None:
    """Reset the given storage rows (and flag them dirty)."""
    for r in rows:
        acc[r, :, :] = 0.0
        zmax[r, :] = -np.inf
        dirty[r, :] = 1


@numba.njit(cache=True, nogil=True)
def clear_cols(acc: np.ndarray, zmax: np.ndarray, dirty: np.ndarray, cols: np.ndarray) -> None:
    """Reset the given storage columns (and flag them dirty)."""
    for c in cols:
        acc[:, c, :] = 0.0
        zmax[:, c] = -np.inf
        dirty[:, c] = 1


@numba.njit(cache=True, nogil=True, inline="always")
def _translate(src: np.ndarray, tx: float, ty: float, dst: np.ndarray) -> None:
    """dst = moments `src` with the points shifted by (tx, ty) (layout of the module docstring)."""
    n = src[0]
    dst[0] = n
    dst[1] = src[1] + n * tx
    dst[2] = src[2] + n * ty
    dst[3] = src[3]
    dst[4] = src[4] + 2.0 * tx * src[1] + n * tx * tx
    dst[5] = src[5] + tx * src[2] + ty * src[1] + n * tx * ty
    dst[6] = src[6] + tx * src[3]
    dst[7] = src[7] + 2.0 * ty * src[2] + n * ty * ty
    dst[8] = src[8] + ty * src[3]
    dst[9] = src[9]


@numba.njit(cache=True, nogil=True, fastmath={"contract"})
def update_layers(
    acc: np.ndarray,
    zmax: np.ndarray,
    dirty: np.ndarray,
    near: np.ndarray,
    gst: np.ndarray,
    r0: int,
    c0: int,
    res: float,
    z_ref: float,
    min_points_slope: int,
    elevation: np.ndarray,
    roughness: np.ndarray,
    slope: np.ndarray,
    count: np.ndarray,
    max_height: np.ndarray,
) -> int:
    """Bring the storage-order (H, W) layers up to date with the moments, where they changed.

    `dirty` flags the storage cells whose moments changed since the last call (inserted into or
    cleared): their per-cell layers are recomputed, and their moments are restated in `gst`
    (H, W, 10) with x, y in the storage grid's frame, which a roll does not move. A slope
    depends on the cell and its 8 neighbours, so the slopes of the dirty cells' storage
    neighbours (flagged in the scratch mask `near`, wrapping: a superset of the neighbours
    under the old and the new offset after a roll) are recomputed by summing the `gst` of their
    logical 3 x 3 neighbourhood (shifted by the grid's size where it wraps in storage). Both
    masks are cleared. Same layers and definitions as `compute_layers`, which does the whole
    map; this costs the cells one scan touched (a few per cent of the map), not the map.
    Returns the number of slopes recomputed.
    """
    h, w = zmax.shape
    for r in range(h):
        cy = (r + 0.5) * res
        for c in range(w):
            if dirty[r, c] == 0:
                continue
            dirty[r, c] = 0
            a = acc[r, c]
            _cell_layers(a, zmax[r, c], z_ref, r, c, elevation, roughness, count, max_height)
            _translate(a, (c + 0.5) * res, cy, gst[r, c])  # all zero for an empty cell
            for dr in range(-1, 2):
                rr = r + dr
                rr = rr + h if rr < 0 else (rr - h if rr >= h else rr)
                for dc in range(-1, 2):
                    cc = c + dc
                    cc = cc + w if cc < 0 else (cc - w if cc >= w else cc)
                    near[rr, cc] = 1
    m = 0
    for r in range(h):
        for c in range(w):
            if near[r, c] != 0:
                m += 1
    cov = np.empty((6, m), dtype=np.float64)
    cell_r = np.empty(m, dtype=np.int64)
    cell_c = np.empty(m, dtype=np.int64)
    s = np.empty(N_MOMENTS, dtype=np.float64)
    t = np.empty(N_MOMENTS, dtype=np.float64)
    span_y = h * res
    span_x = w * res
    m = 0
    for r in range(h):
        i = r - r0
        i = i + h if i < 0 else i
        for c in range(w):
            if near[r, c] == 0:
                continue
            near[r, c] = 0
            slope[r, c] = np.nan
            if count[r, c] <= 0.0:
                continue
            j = c - c0
            j = j + w if j < 0 else j
            for q in range(N_MOMENTS):
                s[q] = 0.0
            for di in range(-1, 2):
                if i + di < 0 or i + di >= h:  # beyond the map's logical edge
                    continue
                rr = r + di
                ty = 0.0
                if rr < 0:
                    rr += h
                    ty = -span_y
                elif rr >= h:
                    rr -= h
                    ty = span_y
                for dj in range(-1, 2):
                    if j + dj < 0 or j + dj >= w:
                        continue
                    cc = c + dj
                    tx = 0.0
                    if cc < 0:
                        cc += w
                        tx = -span_x
                    elif cc >= w:
                        cc -= w
                        tx = span_x
                    g = gst[rr, cc]
                    if g[0] <= 0.0:
                        continue
                    if tx != 0.0 or ty != 0.0:
                        _translate(g, tx, ty, t)
                        for q in range(N_MOMENTS):
                            s[q] += t[q]
                    else:
                        for q in range(N_MOMENTS):
                            s[q] += g[q]
            sn = s[0]
            if sn < min_points_slope:
                continue
            inv = 1.0 / sn
            mx = s[1] * inv
            my = s[2] * inv
            mz = s[3] * inv
            cov[0, m] = s[4] * inv - mx * mx
            cov[1, m] = s[5] * inv - mx * my
            cov[2, m] = s[6] * inv - mx * mz
            cov[3, m] = s[7] * inv - my * my
            cov[4, m] = s[8] * inv - my * mz
            cov[5, m] = s[9] * inv - mz * mz
            cell_r[m] = r
            cell_c[m] = c
            m += 1
    out = np.empty(m, dtype=np.float64)
    slope_from_covariance(
        cov[0, :m], cov[1, :m], cov[2, :m], cov[3, :m], cov[4, :m], cov[5, :m], out
    )
    for q in range(m):
        slope[cell_r[q], cell_c[q]] = np.float32(out[q])
    return m


@numba.njit(cache=True, nogil=True, parallel=True)
def restate_all(acc: np.ndarray, res: float, gst: np.ndarray, dirty: np.ndarray) -> None:
    """`gst` of every cell (see `update_layers`) and every dirty flag cleared: the state
    `update_layers` leaves, after `compute_layers` has done the whole map."""
    h, w = dirty.shape
    for r in numba.prange(h):
        cy = (r + 0.5) * res
        for c in range(w):
            _translate(acc[r, c], (c + 0.5) * res, cy, gst[r, c])
            dirty[r, c] = 0


@numba.njit(cache=True, nogil=True)
def to_storage(src: np.ndarray, r0: int, c0: int, out: np.ndarray) -> None:
    """out[(i + r0) % H, (j + c0) % W] = src[i, j]: a logical-order layer in storage order."""
    h, w = src.shape
    for i in range(h):
        si = i + r0
        si = si - h if si >= h else si
        for j in range(w - c0):
            out[si, j + c0] = src[i, j]
        for j in range(w - c0, w):
            out[si, j + c0 - w] = src[i, j]


@numba.njit(cache=True, nogil=True)
def to_logical(src: np.ndarray, r0: int, c0: int, out: np.ndarray) -> None:
    """out[i, j] = src[(i + r0) % H, (j + c0) % W]: a storage-order layer in logical order."""
    h, w = src.shape
    for i in range(h):
        si = i + r0
        si = si - h if si >= h else si
        for j in range(w - c0):
            out[i, j] = src[si, j + c0]
        for j in range(w - c0, w):
            out[i, j] = src[si, j + c0 - w]


@numba.njit(cache=True, nogil=True, parallel=True)
def height_above_ground(elevation: np.ndarray, r: int, out: np.ndarray) -> None:
    """out = elevation - (lowest elevation within a (2r+1)^2 window); NaN stays NaN.

    NaN (unknown) cells are ignored by the window. A separable erosion, O(1) per cell (van
    Herk / Gil-Werman on blocks of 2r + 1): along each row, on a copy padded with +inf (NaN
    read as +inf), so the block scans test no bounds; then down the columns with whole rows as
    vectors, on the row minima padded by r rows of +inf, so every pass reads and writes
    contiguous memory without a branch per cell (twice as fast as testing the bounds cell by
    cell, the same values).
    """
    h, w = elevation.shape
    k = 2 * r + 1
    inf = np.float32(np.inf)
    mh = ((h + 2 * r + k - 1) // k) * k
    # padded row t holds row t - r's minima; the r rows above and every row below are +inf
    rowmin = np.empty((mh, w), dtype=np.float32)
    for t in range(r):
        for j in range(w):
            rowmin[t, j] = inf
    for t in range(h + r, mh):
        for j in range(w):
            rowmin[t, j] = inf
    mw = ((w + 2 * r + k - 1) // k) * k
    chunks = min(h, 8)  # bands of rows, each with its own buffers (numba's threads share them)
    for q in numba.prange(chunks):
        pad = np.empty(mw, dtype=np.float32)
        g = np.empty(mw, dtype=np.float32)
        s = np.empty(mw, dtype=np.float32)
        for t in range(r):
            pad[t] = inf
        for t in range(r + w, mw):
            pad[t] = inf
        for i in range(q * h // chunks, (q + 1) * h // chunks):
            for j in range(w):
                v = elevation[i, j]
                pad[r + j] = inf if math.isnan(v) else v
            for b in range(0, mw, k):
                cur = inf
                for t in range(b, b + k):
                    v = pad[t]
                    cur = v if v < cur else cur
                    g[t] = cur
                cur = inf
                for t in range(b + k - 1, b - 1, -1):
                    v = pad[t]
                    cur = v if v < cur else cur
                    s[t] = cur
            # window [j - r, j + r] is padded [j, j + 2r]: suffix min from j, prefix to j + 2r
            for j in range(w):
                a = s[j]
                c = g[j + 2 * r]
                rowmin[r + i, j] = a if a < c else c
    # Column pass: prefix minima gm and suffix minima sm within each block of k padded rows;
    # the window of row i is padded rows [i, i + 2r].
    gm = np.empty((mh, w), dtype=np.float32)
    sm = np.empty((mh, w), dtype=np.float32)
    for b in numba.prange(mh // k):
        t0 = b * k
        t1 = t0 + k - 1
        for j in range(w):
            gm[t0, j] = rowmin[t0, j]
            sm[t1, j] = rowmin[t1, j]
        for t in range(t0 + 1, t1 + 1):
            for j in range(w):
                v = rowmin[t, j]
                p = gm[t - 1, j]
                gm[t, j] = v if v < p else p
        for t in range(t1 - 1, t0 - 1, -1):
            for j in range(w):
                v = rowmin[t, j]
                p = sm[t + 1, j]
                sm[t, j] = v if v < p else p
    for i in numba.prange(h):
        for j in range(w):
            v = elevation[i, j]
            a = sm[i, j]
            c = gm[i + 2 * r, j]
            ground = a if a < c else c
            out[i, j] = np.float32(np.nan) if math.isnan(v) else v - ground


@numba.njit(cache=True, nogil=True, parallel=True)
def nature_cost(
    height: np.ndarray,
    slope: np.ndarray,
    roughness: np.ndarray,
    inv_h: float,
    inv_s: float,
    inv_r: float,
    out: np.ndarray,
) -> None:
    """out (3, H, W) = clip(layer / normaliser, 0, 1) for height, slope, roughness; NaN -> 0."""
    h, w = height.shape
    for i in numba.prange(h):
        for j in range(w):
            for c in range(3):
                if c == 0:
                    v = height[i, j] * inv_h
                elif c == 1:
                    v = slope[i, j] * inv_s
                else:
                    v = roughness[i, j] * inv_r
                if not (v > 0.0):  # NaN or negative
                    v = 0.0
                elif v > 1.0:
                    v = 1.0
                out[c, i, j] = v


# Constraint evidence (GridMapConfig.constraint == "evidence"): per storage cell, four float32
# counters in an (EV_LAYERS, H, W) array and the id of the last scan that hit it, int64 (H, W).
EV_PASS, EV_NEAR, EV_SCANS, EV_TRAVERSED = 0, 1, 2, 3
EV_LAYERS = 4


@numba.njit(cache=True, nogil=True)
def clear_evidence(ev: np.ndarray, last: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
    """Reset the evidence of the given storage rows and columns (the cells a roll forgets)."""
    for r in rows:
        ev[:, r, :] = 0.0
        last[r, :] = -1
    for c in cols:
        ev[:, :, c] = 0.0
        last[:, c] = -1


@numba.njit(cache=True, nogil=True)
def _storage(i: int, j: int, r0: int, c0: int, h: int, w: int) -> tuple[int, int]:
    si = i + r0
    if si >= h:
        si -= h
    sj = j + c0
    if sj >= w:
        sj -= w
    return si, sj


@numba.njit(cache=True, nogil=True, fastmath=False)
def walk_rays(
    pts: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    z_lo: float,
    z_hi: float,
    r0: int,
    c0: int,
    sensor: np.ndarray,
    stride: int,
    end_skip: float,
    top_margin: float,
    zmax: np.ndarray,
    ev: np.ndarray,
) -> int:
    """The free-space evidence of one scan taken at `sensor` (after `insert_points` took its
    points and counted its returns).

    Of the points `insert_points` keeps (finite, inside, within [z_lo, z_hi]), every
    `stride`-th kept point's ray is walked cell by cell (a 2-D DDA, Amanatides & Woo) from the
    sensor to `end_skip` metres before the return, clipped to the map: each cell with returns
    (`zmax` finite) that the ray crosses at least `top_margin` below its highest return gains
    `stride` passes. Returns the rays walked. The storage cell is stepped with the logical one
    (wrapping at the storage edge) and the arrays indexed flat, rather than the storage cell
    computed anew at each step: 20 % less time, the same steps.
    """
    h, w = zmax.shape
    inv = 1.0 / res
    sx = sensor[0]
    sy = sensor[1]
    sz = sensor[2]
    zf = zmax.reshape(-1)
    passes = ev[EV_PASS].reshape(-1)
    p = pts.reshape(-1)
    ax = (sx - ox) * inv
    ay = (sy - oy) * inv
    kept = 0
    walked = 0
    for k in range(pts.shape[0]):
        x = np.float64(p[3 * k])
        y = np.float64(p[3 * k + 1])
        z = np.float64(p[3 * k + 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        if z < z_lo or z > z_hi:
            continue
        fx = (x - ox) * inv
        fy = (y - oy) * inv
        if fx < 0.0 or fy < 0.0 or fx >= w or fy >= h:
            continue
        ex = x - sx
        ey = y - sy
        ez = z - sz
        kept += 1
        if (kept - 1) % stride != 0:
            continue
        length = math.sqrt(ex * ex + ey * ey)
        if length <= end_skip or length <= 0.0:
            continue
        walked += 1
        dx = fx - ax
        dy = fy - ay
        t0 = 0.0
        t1 = 1.0 - end_skip / length
        if dx != 0.0:
            ta = (0.0 - ax) / dx
            tb = (w - ax) / dx
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        elif ax < 0.0 or ax >= w:
            continue
        if dy != 0.0:
            ta = (0.0 - ay) / dy
            tb = (h - ay) / dy
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        elif ay < 0.0 or ay >= h:
            continue
        if t0 >= t1:
            continue
        px = ax + t0 * dx
        py = ay + t0 * dy
        j = min(max(int(math.floor(px)), 0), w - 1)
        i = min(max(int(math.floor(py)), 0), h - 1)
        step_j = 1 if dx > 0.0 else -1
        step_i = 1 if dy > 0.0 else -1
        if dx != 0.0:
            nxt = j + 1 if dx > 0.0 else j
            tmx = (nxt - ax) / dx
            tdx = abs(1.0 / dx)
        else:
            tmx = math.inf
            tdx = math.inf
        if dy != 0.0:
            nyt = i + 1 if dy > 0.0 else i
            tmy = (nyt - ay) / dy
            tdy = abs(1.0 / dy)
        else:
            tmy = math.inf
            tdy = math.inf
        # The storage cell, stepped with the logical one (wrapping at the storage edge).
        si = i + r0
        si = si - h if si >= h else si
        sj = j + c0
        sj = sj - w if sj >= w else sj
        # The logical steps left before the ray leaves the map, along each axis.
        left_j = (w - 1 - j) if step_j > 0 else j
        left_i = (h - 1 - i) if step_i > 0 else i
        wrap_j = w if step_j > 0 else -w  # subtracted when sj leaves [0, w)
        wrap_i = h if step_i > 0 else -h
        t = t0
        while t < t1:
            tn = min(tmx, tmy, t1)
            za = sz + t * ez
            zb = sz + tn * ez
            ztop = za if za > zb else zb
            c = si * w + sj
            if np.float64(zf[c]) >= ztop + top_margin:  # -inf (no returns) never
                passes[c] += stride
            if tmx < tmy:
                if left_j == 0:
                    break
                left_j -= 1
                sj += step_j
                if sj < 0 or sj >= w:
                    sj -= wrap_j
                t = tmx
                tmx += tdx
            else:
                if left_i == 0:
                    break
                left_i -= 1
                si += step_i
                if si < 0 or si >= h:
                    si -= wrap_i
                t = tmy
                tmy += tdy
    return walked


@numba.njit(cache=True, nogil=True)
def mark_footprint(
    cx: float,
    cy: float,
    cos_yaw: float,
    sin_yaw: float,
    half_l: float,
    half_w: float,
    ox: float,
    oy: float,
    res: float,
    r0: int,
    c0: int,
    ev: np.ndarray,
) -> int:
    """Flag the cells whose centres lie under the rectangle (centre, yaw, half sides) as
    traversed and restart their near-return count (strong new evidence must come after).
    Returns the cells marked."""
    _, h, w = ev.shape
    reach = abs(half_l * cos_yaw) + abs(half_w * sin_yaw)
    reach_y = abs(half_l * sin_yaw) + abs(half_w * cos_yaw)
    j0 = max(0, int(math.floor((cx - reach - ox) / res)))
    j1 = min(w - 1, int(math.floor((cx + reach - ox) / res)))
    i0 = max(0, int(math.floor((cy - reach_y - oy) / res)))
    i1 = min(h - 1, int(math.floor((cy + reach_y - oy) / res)))
    n = 0
    for i in range(i0, i1 + 1):
        py = oy + (i + 0.5) * res - cy
        for j in range(j0, j1 + 1):
            px = ox + (j + 0.5) * res - cx
            u = px * cos_yaw + py * sin_yaw
            v = -px * sin_yaw + py * cos_yaw
            if abs(u) <= half_l and abs(v) <= half_w:
                si, sj = _storage(i, j, r0, c0, h, w)
                ev[EV_TRAVERSED, si, sj] = 1.0
                ev[EV_NEAR, si, sj] = 0.0
                n += 1
    return n


@numba.njit(cache=True, nogil=True)
def permeable(
    passes: np.ndarray, count: np.ndarray, r: int, fraction: float, out: np.ndarray
) -> None:
    """out[i, j] = the window of half-side r around (i, j) holds passes, at least `fraction` of
    passes + returns (cells beyond the edge count 0; NaN counts 0). Separable running sums:
    O(1) a cell, float64 (exact for counts)."""
    h, w = passes.shape
    rows_p = np.zeros((h, w), dtype=np.float64)
    rows_c = np.zeros((h, w), dtype=np.float64)
    for i in range(h):
        sp = 0.0
        sc = 0.0
        # running window [j - r, j + r] along the row
        for j in range(min(r, w)):
            vp = passes[i, j]
            vc = count[i, j]
            sp += vp if vp == vp else 0.0
            sc += vc if vc == vc else 0.0
        for j in range(w):
            a = j + r
            if a < w:
                vp = passes[i, a]
                vc = count[i, a]
                sp += vp if vp == vp else 0.0
                sc += vc if vc == vc else 0.0
            b = j - r - 1
            if b >= 0:
                vp = passes[i, b]
                vc = count[i, b]
                sp -= vp if vp == vp else 0.0
                sc -= vc if vc == vc else 0.0
            rows_p[i, j] = sp
            rows_c[i, j] = sc
    col_p = np.zeros(w, dtype=np.float64)
    col_c = np.zeros(w, dtype=np.float64)
    for i in range(min(r, h)):
        for j in range(w):
            col_p[j] += rows_p[i, j]
            col_c[j] += rows_c[i, j]
    for i in range(h):
        a = i + r
        if a < h:
            for j in range(w):
                col_p[j] += rows_p[a, j]
                col_c[j] += rows_c[a, j]
        b = i - r - 1
        if b >= 0:
            for j in range(w):
                col_p[j] -= rows_p[b, j]
                col_c[j] -= rows_c[b, j]
        for j in range(w):
            p = col_p[j]
            out[i, j] = p > 0.5 and p >= fraction * (p + col_c[j])


@numba.njit(cache=True, nogil=True)
def evidence_mask(
    known: np.ndarray,
    height: np.ndarray,
    count: np.ndarray,
    roughness: np.ndarray,
    slope: np.ndarray,
    passes: np.ndarray,
    near: np.ndarray,
    scans: np.ndarray,
    traversed: np.ndarray,
    lethal_height: float,
    min_points: float,
    max_roughness: float,
    max_slope: float,
    r: int,
    fraction: float,
    min_returns: float,
    min_scans: float,
    traversed_returns: float,
    out: np.ndarray,
) -> int:
    """The "evidence" constraint rule in one pass (`gridmap.constraint_mask`): out = the
    height rule's cells (known, taller than `lethal_height` above ground, at least
    `min_points` returns, not rougher than `max_roughness`, not steeper than `max_slope`;
    NaN passes the last two) that are not permeable, are confirmed and are not cleared.

    Permeability is judged at the tall cells only (a few per cent of the map), by the sums of
    passes and returns over the (2r + 1)^2 window around each (cells beyond the edge count 0;
    NaN counts 0), the same exact float64 sums of counts as `permeable`'s running ones over the
    whole map. Returns the lethal cells.
    """
    h, w = known.shape
    n = 0
    for i in range(h):
        for j in range(w):
            out[i, j] = False
            if not known[i, j] or not height[i, j] > lethal_height:
                continue
            if not count[i, j] >= min_points:
                continue
            if roughness[i, j] > max_roughness or slope[i, j] > max_slope:
                continue
            nr = near[i, j]
            if not (nr >= min_returns or scans[i, j] >= min_scans):
                continue
            if traversed[i, j] and nr < traversed_returns:
                continue
            sp = 0.0
            sc = 0.0
            for a in range(max(i - r, 0), min(i + r + 1, h)):
                for b in range(max(j - r, 0), min(j + r + 1, w)):
                    vp = passes[a, b]
                    vc = count[a, b]
                    sp += vp if vp == vp else 0.0
                    sc += vc if vc == vc else 0.0
            if sp > 0.5 and sp >= fraction * (sp + sc):
                continue  # permeable
            out[i, j] = True
            n += 1
    return n


# Plane fit over a window of the elevation layer (GridMapConfig.cn == "planefit").
PF_MOMENTS = 10  # w, u, v, e, uu, uv, vv, ue, ve, ee (u = column, v = row, in cells)
PF_ROW = 6  # n, su, suu, se, sue, see: a cell's row segment [j - r, j + r], u relative to j
PF_COLLINEAR = 1e-3
"""Windows whose cells' det / trace^2 of the (u, v) covariance is below this lie (close to) on a
line and define no plane."""


@numba.njit(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy")
def _pf_solve(
    q: np.ndarray, m: int, min_cells: int, res: float, slope: np.ndarray, rough: np.ndarray
) -> None:
    """slope[t], rough[t] (t < m): the least-squares plane of the window moments q[:, t]
    (PF_MOMENTS, >= m); NaN where there is none.

    Works on n^2 times the covariances (g = n * s_xy - s_x * s_y). With integer cell
    coordinates the (u, v) part is integer arithmetic, exact in float64 in any coordinate
    frame (for windows up to 21 cells a side; wider ones hold too many cells to come near the
    collinear threshold), so whether a window is refused (fewer than `min_cells` or 3 cells,
    or collinear: det < PF_COLLINEAR trace^2) does not depend on rounding: the kernels that
    sum the same cells refuse the same windows. Branch-free (selects only, atan by the polynomial of
    `slope_from_covariance`, |error| < 1e-5 rad) so that LLVM vectorises the loop.
    """
    inv_res = 1.0 / res
    for t in range(m):
        n = q[0, t]
        su = q[1, t]
        sv = q[2, t]
        se = q[3, t]
        guu = n * q[4, t] - su * su
        guv = n * q[5, t] - su * sv
        gvv = n * q[6, t] - sv * sv
        gue = n * q[7, t] - su * se
        gve = n * q[8, t] - sv * se
        gee = n * q[9, t] - se * se
        det = guu * gvv - guv * guv
        tr = guu + gvv
        ok = (n >= min_cells) & (n >= 3.0) & (det > PF_COLLINEAR * tr * tr)
        inv = 1.0 / (det if ok else 1.0)
        a = (gvv * gue - guv * gve) * inv
        b = (guu * gve - guv * gue) * inv
        den = n * (n - 3.0)
        var = (gee - a * gue - b * gve) / (den if den > 0.0 else 1.0)
        var = var if (n > 3.0) & (var > 0.0) else 0.0
        g = math.sqrt(a * a + b * b) * inv_res  # tan of the slope
        big = g > 1.0
        x = 1.0 / g if big else g
        x2 = x * x
        at = x * (_AT1 + x2 * (_AT3 + x2 * (_AT5 + x2 * (_AT7 + x2 * (_AT9 + x2 * _AT11)))))
        at = 0.5 * math.pi - at if big else at
        slope[t] = at if ok else math.nan
        rough[t] = math.sqrt(var) if ok else math.nan


@numba.njit(cache=True, nogil=True, inline="always")
def _pf_row(elevation: np.ndarray, i: int, z_ref: float, r: int, out: np.ndarray) -> None:
    """out (10, W): the plane-fit moments of row i summed along the row over [j - r, j + r]
    (running sums: a cell enters at j + r and leaves after j - r; no allocation)."""
    w = elevation.shape[1]
    v = float(i)
    n = su = se = suu = sue = see = 0.0
    for t in range(-r, w):
        for side in range(2):
            a = t + r if side == 0 else t - r - 1  # enters, leaves
            if a < 0 or a >= w:
                continue
            e = elevation[i, a]
            if math.isnan(e):
                continue
            sg = 1.0 if side == 0 else -1.0
            x = e - z_ref
            u = float(a)
            n += sg
            su += sg * u
            se += sg * x
            suu += sg * u * u
            sue += sg * u * x
            see += sg * x * x
        if t >= 0:
            out[0, t] = n
            out[1, t] = su
            out[2, t] = v * n
            out[3, t] = se
            out[4, t] = suu
            out[5, t] = v * su
            out[6, t] = v * v * n
            out[7, t] = sue
            out[8, t] = v * se
            out[9, t] = see


@numba.njit(cache=True, nogil=True, parallel=True, fastmath={"contract"})
def plane_fit(
    elevation: np.ndarray,
    z_ref: float,
    r: int,
    min_cells: int,
    res: float,
    slope_out: np.ndarray,
    rough_out: np.ndarray,
    blocks: int,
) -> None:
    """A least-squares plane through the known cells of each (2r+1)² window of the elevation.

    For every known cell, the plane e = a u + b v + c is fitted to the elevations of the known
    cells within r cells (u, v: the cells' centres), as grid_map's normal and roughness filters
    do: `slope_out` is the angle of its normal from vertical, atan(|(a, b)| / res), radians;
    `rough_out` the RMS of the residuals about it (n / (n - 3) corrected), metres. NaN where
    the cell is unknown, fewer than `min_cells` (>= 3) window cells are known, or they lie on a
    line (`_pf_solve`). Rows are split into `blocks` bands in parallel; each keeps the
    row-summed moments of its window's 2r + 1 rows in a ring and a running column sum (nothing
    of the map's size is allocated). The whole-map form of `plane_fit_update`, which
    `GridMap.layers` uses.
    """
    h, w = elevation.shape
    band = (h + blocks - 1) // blocks
    k = 2 * r + 1
    for b in numba.prange(blocks):
        b0 = b * band
        b1 = min(h, b0 + band)
        if b0 >= b1:
            continue
        ring = np.zeros((k, PF_MOMENTS, w), dtype=np.float64)
        col = np.zeros((PF_MOMENTS, w), dtype=np.float64)
        sl = np.empty(w, dtype=np.float64)
        ro = np.empty(w, dtype=np.float64)
        for t in range(max(0, b0 - r), min(h, b0 + r)):  # rows b0 - r .. b0 + r - 1
            _pf_row(elevation, t, z_ref, r, ring[t % k])
            col += ring[t % k]
        for i in range(b0, b1):
            top = i + r
            if top < h:
                _pf_row(elevation, top, z_ref, r, ring[top % k])
                for m in range(PF_MOMENTS):
                    for j in range(w):
                        col[m, j] += ring[top % k, m, j]
            _pf_solve(col, w, min_cells, res, sl, ro)
            for j in range(w):
                unknown = math.isnan(elevation[i, j])
                slope_out[i, j] = np.float32(np.nan) if unknown else np.float32(sl[j])
                rough_out[i, j] = np.float32(np.nan) if unknown else np.float32(ro[j])
            low = i - r
            if low >= 0:
                for m in range(PF_MOMENTS):
                    for j in range(w):
                        col[m, j] -= ring[low % k, m, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _pf_segment(
    elevation: np.ndarray, sr: int, sc: int, c0: int, z_ref: float, r: int, rows: np.ndarray
) -> None:
    """rows[sr, sc] = the PF_ROW sums of storage cell (sr, sc)'s row segment [j - r, j + r]
    (j its logical column; clipped at the logical edges, wrapping in storage)."""
    w = elevation.shape[1]
    j = sc - c0
    j = j + w if j < 0 else j
    lo = max(-r, -j)
    hi = min(r, w - 1 - j)
    n = 0.0
    su = 0.0
    suu = 0.0
    se = 0.0
    sue = 0.0
    see = 0.0
    for d in range(lo, hi + 1):
        c = sc + d
        c = c - w if c >= w else (c + w if c < 0 else c)
        e = elevation[sr, c]
        known = not math.isnan(e)  # selects, not a branch: known cells come in no order
        one = 1.0 if known else 0.0
        x = (e - z_ref) if known else 0.0
        u = float(d)
        n += one
        su += one * u
        suu += one * u * u
        se += x
        sue += u * x
        see += x * x
    rows[sr, sc, 0] = n
    rows[sr, sc, 1] = su
    rows[sr, sc, 2] = suu
    rows[sr, sc, 3] = se
    rows[sr, sc, 4] = sue
    rows[sr, sc, 5] = see


@numba.njit(cache=True, nogil=True, inline="always")
def _pf_gather(sr: int, sc: int, r0: int, r: int, rows: np.ndarray, q: np.ndarray, t: int) -> None:
    """q[:, t] = the window moments of storage cell (sr, sc): the row segments of its logical
    column (clipped at the logical edges, wrapping in storage), v relative to the cell."""
    h = rows.shape[0]
    i = sr - r0
    i = i + h if i < 0 else i
    lo = max(-r, -i)
    hi = min(r, h - 1 - i)
    n = 0.0
    su = 0.0
    sv = 0.0
    se = 0.0
    suu = 0.0
    suv = 0.0
    svv = 0.0
    sue = 0.0
    sve = 0.0
    see = 0.0
    for d in range(lo, hi + 1):
        rr = sr + d
        rr = rr - h if rr >= h else (rr + h if rr < 0 else rr)
        v = float(d)
        q0 = rows[rr, sc, 0]
        q1 = rows[rr, sc, 1]
        q3 = rows[rr, sc, 3]
        n += q0
        su += q1
        sv += v * q0
        se += q3
        suu += rows[rr, sc, 2]
        suv += v * q1
        svv += v * v * q0
        sue += rows[rr, sc, 4]
        sve += v * q3
        see += rows[rr, sc, 5]
    q[0, t] = n
    q[1, t] = su
    q[2, t] = sv
    q[3, t] = se
    q[4, t] = suu
    q[5, t] = suv
    q[6, t] = svv
    q[7, t] = sue
    q[8, t] = sve
    q[9, t] = see


@numba.njit(cache=True, nogil=True, inline="always")
def _pf_fit_row(
    elevation: np.ndarray,
    sr: int,
    r0: int,
    r: int,
    min_cells: int,
    res: float,
    rows: np.ndarray,
    fitmask: np.ndarray,
    every: bool,
    q: np.ndarray,
    idx: np.ndarray,
    sl: np.ndarray,
    ro: np.ndarray,
    slope: np.ndarray,
    rough: np.ndarray,
) -> int:
    """The fits of storage row sr's flagged cells (all if `every`; flags cleared): the known
    ones gathered into q, solved together (`_pf_solve`), scattered back. Returns them."""
    w = elevation.shape[1]
    m = 0
    for sc in range(w):
        if not every:
            if fitmask[sr, sc] == 0:
                continue
            fitmask[sr, sc] = 0
        if math.isnan(elevation[sr, sc]):
            slope[sr, sc] = np.nan
            rough[sr, sc] = np.nan
            continue
        _pf_gather(sr, sc, r0, r, rows, q, m)
        idx[m] = sc
        m += 1
    _pf_solve(q, m, min_cells, res, sl, ro)
    for t in range(m):
        slope[sr, idx[t]] = np.float32(sl[t])
        rough[sr, idx[t]] = np.float32(ro[t])
    return m


@numba.njit(cache=True, nogil=True, fastmath={"contract"})
def plane_fit_update(
    elevation: np.ndarray,
    changed: np.ndarray,
    rowmask: np.ndarray,
    fitmask: np.ndarray,
    r0: int,
    c0: int,
    z_ref: float,
    r: int,
    min_cells: int,
    res: float,
    rows: np.ndarray,
    slope: np.ndarray,
    rough: np.ndarray,
    whole: bool,
) -> int:
    """`plane_fit` of the storage-order elevation (H, W), brought up to date where it changed.

    `changed` (H, W) uint8 flags the storage cells whose elevation (or known state) changed
    since the last call; it is read, not cleared. A cell's fit depends on the cells within r
    of it, so the fits redone are those of the flagged cells dilated by r in storage, wrapping:
    a superset of the windows under the old and the new offset after a roll (the cells a roll
    clears are flagged, and the logical seam only moves across them). Each redone cell sums
    its window in its logical frame, clipped at the map's logical edges, in two steps:
    `rows` (H, W, PF_ROW) float64 keeps every cell's row segment [j - r, j + r] (u relative to
    the cell, so the sums are exact integers where they count cells), redone where a flagged
    cell lies within r along the row; the fit then sums the 2r + 1 segments of its column.
    `rowmask` and `fitmask` are scratch (H, W) uint8 masks, zero on entry and on exit. `whole`
    redoes every cell (the first call, after a clear or a jump). `slope` and `rough` (H, W)
    float32, storage order, as `plane_fit`'s outputs. Returns the fits redone (known cells).
    """
    h, w = elevation.shape
    q = np.empty((PF_MOMENTS, w), dtype=np.float64)  # one row's window moments
    idx = np.empty(w, dtype=np.int64)
    sl = np.empty(w, dtype=np.float64)
    ro = np.empty(w, dtype=np.float64)
    if whole:
        for sr in range(h):
            for sc in range(w):
                _pf_segment(elevation, sr, sc, c0, z_ref, r, rows)
        done = 0
        for sr in range(h):
            done += _pf_fit_row(
                elevation, sr, r0, r, min_cells, res, rows, fitmask, True, q, idx, sl, ro,
                slope, rough,
            )  # fmt: skip
        return done
    # Dilate along the rows, then down the columns; the rows with a flag are noted so that
    # only they are scanned, in storage order (which keeps `rows` in cache).
    rowany = np.zeros(h, dtype=np.uint8)
    for sr in range(h):
        for sc in range(w):
            if changed[sr, sc] == 0:
                continue
            rowany[sr] = 1
            for d in range(-r, r + 1):
                c = sc + d
                c = c - w if c >= w else (c + w if c < 0 else c)
                rowmask[sr, c] = 1
    fitany = np.zeros(h, dtype=np.uint8)
    for sr in range(h):
        if rowany[sr] == 0:
            continue
        for sc in range(w):
            if rowmask[sr, sc] == 0:
                continue
            rowmask[sr, sc] = 0
            _pf_segment(elevation, sr, sc, c0, z_ref, r, rows)
            for d in range(-r, r + 1):
                rr = sr + d
                rr = rr - h if rr >= h else (rr + h if rr < 0 else rr)
                fitmask[rr, sc] = 1
                fitany[rr] = 1
    done = 0
    for sr in range(h):
        if fitany[sr] != 0:
            done += _pf_fit_row(
                elevation, sr, r0, r, min_cells, res, rows, fitmask, False, q, idx, sl, ro,
                slope, rough,
            )  # fmt: skip
    return done
