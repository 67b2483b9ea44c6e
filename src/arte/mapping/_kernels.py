"""Numba kernels of the grid map: point insertion and layer computation.

Storage is a circular buffer: logical cell (i, j) lives at storage ((i + r0) % H, (j + c0) % W).
Each cell holds 10 float64 moments of its points, x and y relative to the cell centre and z
relative to the map's reference height, which keeps them exact when the map rolls:

    0 n   1 sx  2 sy  3 sz  4 sxx  5 sxy  6 sxz  7 syy  8 syz  9 szz
"""

from __future__ import annotations

import math

import numba
import numpy as np

N_MOMENTS = 10

COLLINEAR_RATIO = 1e-3
"""Points whose second principal spread is below this fraction of the first (a single scan line
crossing a neighbourhood) define no plane: their slope is NaN."""

# Counter slots of the insertion statistics, in the order the kernel writes them.
STAT_INSERTED, STAT_NONFINITE, STAT_OUTSIDE, STAT_OUT_OF_BAND = 0, 1, 2, 3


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
    stats: np.ndarray,
) -> None:
    """Accumulate (N, 3) float32 world points into `acc` (H, W, 10) and `zmax` (H, W).

    Points that are not finite, fall outside the grid, or have z outside [z_lo, z_hi] are counted
    in `stats` and skipped. `ox, oy` is the logical origin, `r0, c0` the storage offset.
    """
    h, w = zmax.shape
    inv = 1.0 / res
    n_in = 0
    n_nan = 0
    n_out = 0
    n_band = 0
    for k in range(pts.shape[0]):
        x = np.float64(pts[k, 0])
        y = np.float64(pts[k, 1])
        z = np.float64(pts[k, 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            n_nan += 1
            continue
        if z < z_lo or z > z_hi:
            n_band += 1
            continue
        fx = (x - ox) * inv
        fy = (y - oy) * inv
        if fx < 0.0 or fy < 0.0 or fx >= w or fy >= h:
            n_out += 1
            continue
        j = int(fx)
        i = int(fy)
        dx = (fx - j - 0.5) * res
        dy = (fy - i - 0.5) * res
        dz = z - z_ref
        si = i + r0
        if si >= h:
            si -= h
        sj = j + c0
        if sj >= w:
            sj -= w
        a = acc[si, sj]
        a[0] += 1.0
        a[1] += dx
        a[2] += dy
        a[3] += dz
        a[4] += dx * dx
        a[5] += dx * dy
        a[6] += dx * dz
        a[7] += dy * dy
        a[8] += dy * dz
        a[9] += dz * dz
        zf = np.float32(z)
        if zf > zmax[si, sj]:
            zmax[si, sj] = zf
        n_in += 1
    stats[STAT_INSERTED] += n_in
    stats[STAT_NONFINITE] += n_nan
    stats[STAT_OUTSIDE] += n_out
    stats[STAT_OUT_OF_BAND] += n_band


@numba.njit(cache=True, nogil=True, inline="always")
def normal_z(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float) -> float:
    """|z| of the unit eigenvector of the smallest eigenvalue of a symmetric 3 x 3 covariance.

    The smallest eigenvalue is found by Newton's method on the characteristic polynomial
    p(l) = det(A - l I) from l = 0: for a positive semi-definite A, p is convex and decreasing on
    [0, l_min], so the iteration rises monotonically to l_min without overshoot. The eigenvector is
    the largest cross product of two rows of (A - l_min I). No transcendental functions, which
    makes it about twice as fast as the trigonometric closed form. Returns NaN when the points
    are degenerate (one point, or nearly collinear: l_mid < COLLINEAR_RATIO * l_max) and so
    define no normal.
    """
    tr = a00 + a11 + a22
    if not tr > 0.0:
        return math.nan
    c2 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
    det = (
        a00 * (a11 * a22 - a12 * a12)
        - a01 * (a01 * a22 - a12 * a02)
        + a02 * (a01 * a12 - a11 * a02)
    )
    lam = 0.0
    for _ in range(8):
        p = ((tr - lam) * lam - c2) * lam + det
        dp = (2.0 * tr - 3.0 * lam) * lam - c2
        if dp >= 0.0:
            break
        step = p / dp
        lam -= step
        if abs(step) <= 1e-10 * tr:
            break
    s23 = tr - lam  # l_mid + l_max
    p23 = c2 - lam * s23  # l_mid * l_max
    disc = s23 * s23 - 4.0 * p23
    l_mid = 0.5 * (s23 - math.sqrt(disc if disc > 0.0 else 0.0))
    l_max = s23 - l_mid
    if l_mid <= COLLINEAR_RATIO * l_max:
        return math.nan
    r0x = a00 - lam
    r1y = a11 - lam
    r2z = a22 - lam
    # Cross products of the row pairs (0, 1), (0, 2), (1, 2) of A - lam I.
    c1x = a01 * a12 - a02 * r1y
    c1y = a02 * a01 - r0x * a12
    c1z = r0x * r1y - a01 * a01
    c2x = a01 * r2z - a02 * a12
    c2y = a02 * a02 - r0x * r2z
    c2z = r0x * a12 - a01 * a02
    c3x = r1y * r2z - a12 * a12
    c3y = a12 * a02 - a01 * r2z
    c3z = a01 * a12 - r1y * a02
    n1 = c1x * c1x + c1y * c1y + c1z * c1z
    n2 = c2x * c2x + c2y * c2y + c2z * c2z
    n3 = c3x * c3x + c3y * c3y + c3z * c3z
    if n1 >= n2 and n1 >= n3:
        vz = c1z
        nn = n1
    elif n2 >= n3:
        vz = c2z
        nn = n2
    else:
        vz = c3z
        nn = n3
    if nn <= 0.0:
        return math.nan
    return abs(vz) / math.sqrt(nn)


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
    """Moments of logical row i in one map-wide frame into g (W, 10), and, when `write_layers`,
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
        gg = g[j]
        if n <= 0.0:
            if write_layers:
                elevation[i, j] = np.nan
                roughness[i, j] = np.nan
                max_height[i, j] = np.nan
                count[i, j] = 0.0
            for m in range(N_MOMENTS):
                gg[m] = 0.0
            continue
        if write_layers:
            mz = a[3] / n
            elevation[i, j] = np.float32(mz + z_ref)
            var = a[9] / n - mz * mz
            roughness[i, j] = np.float32(math.sqrt(var) if var > 0.0 else 0.0)
            max_height[i, j] = zmax[si, sj]
            count[i, j] = np.float32(n)
        cx = (j + 0.5) * res
        gg[0] = n
        gg[1] = a[1] + n * cx
        gg[2] = a[2] + n * cy
        gg[3] = a[3]
        gg[4] = a[4] + 2.0 * cx * a[1] + n * cx * cx
        gg[5] = a[5] + cx * a[2] + cy * a[1] + n * cx * cy
        gg[6] = a[6] + cx * a[3]
        gg[7] = a[7] + 2.0 * cy * a[2] + n * cy * cy
        gg[8] = a[8] + cy * a[3]
        gg[9] = a[9]


@numba.njit(cache=True, nogil=True)
def _box3(g: np.ndarray, out: np.ndarray) -> None:
    """out[j] = g[j-1] + g[j] + g[j+1] along the row (missing neighbours at the edges count 0)."""
    w = g.shape[0]
    for j in range(w):
        for m in range(N_MOMENTS):
            s = g[j, m]
            if j > 0:
                s += g[j - 1, m]
            if j < w - 1:
                s += g[j + 1, m]
            out[j, m] = s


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
    moments of three consecutive rows in a small ring (cache resident), so nothing of the
    map's size is allocated.
    """
    h, w = zmax.shape
    band = (h + blocks - 1) // blocks
    for b in numba.prange(blocks):
        b0 = b * band
        b1 = min(h, b0 + band)
        if b0 >= b1:
            continue
        g = np.zeros((w, N_MOMENTS), dtype=np.float64)
        ring = np.zeros((3, w, N_MOMENTS), dtype=np.float64)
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
            up = ring[(i - 1) % 3]
            mid = ring[i % 3]
            dn = ring[(i + 1) % 3]
            fu = 1.0 if i > 0 else 0.0
            fd = 1.0 if i + 1 < h else 0.0
            for j in range(w):
                if count[i, j] <= 0.0:
                    slope[i, j] = np.nan
                    continue
                n = fu * up[j, 0] + mid[j, 0] + fd * dn[j, 0]
                if n < min_points_slope:
                    slope[i, j] = np.nan
                    continue
                inv = 1.0 / n
                mx = (fu * up[j, 1] + mid[j, 1] + fd * dn[j, 1]) * inv
                my = (fu * up[j, 2] + mid[j, 2] + fd * dn[j, 2]) * inv
                mz = (fu * up[j, 3] + mid[j, 3] + fd * dn[j, 3]) * inv
                cxx = (fu * up[j, 4] + mid[j, 4] + fd * dn[j, 4]) * inv - mx * mx
                cxy = (fu * up[j, 5] + mid[j, 5] + fd * dn[j, 5]) * inv - mx * my
                cxz = (fu * up[j, 6] + mid[j, 6] + fd * dn[j, 6]) * inv - mx * mz
                cyy = (fu * up[j, 7] + mid[j, 7] + fd * dn[j, 7]) * inv - my * my
                cyz = (fu * up[j, 8] + mid[j, 8] + fd * dn[j, 8]) * inv - my * mz
                czz = (fu * up[j, 9] + mid[j, 9] + fd * dn[j, 9]) * inv - mz * mz
                nz = normal_z(cxx, cxy, cxz, cyy, cyz, czz)
                if math.isnan(nz):
                    slope[i, j] = np.nan
                else:
                    slope[i, j] = np.float32(math.acos(min(1.0, nz)))


@numba.njit(cache=True, nogil=True)
def clear_rows(acc: np.ndarray, zmax: np.ndarray, rows: np.ndarray) -> None:
    """Reset the given storage rows."""
    for r in rows:
        acc[r, :, :] = 0.0
        zmax[r, :] = -np.inf


@numba.njit(cache=True, nogil=True)
def clear_cols(acc: np.ndarray, zmax: np.ndarray, cols: np.ndarray) -> None:
    """Reset the given storage columns."""
    for c in cols:
        acc[:, c, :] = 0.0
        zmax[:, c] = -np.inf


@numba.njit(cache=True, nogil=True)
def _min1d(src: np.ndarray, dst: np.ndarray, r: int, pad_g: np.ndarray, pad_h: np.ndarray) -> None:
    """dst[x] = min(src[x - r .. x + r]) (outside counts +inf), van Herk / Gil-Werman: O(1) a cell."""
    n = src.shape[0]
    k = 2 * r + 1
    m = pad_g.shape[0]  # >= n + 2r, a multiple of k
    inf = np.float32(np.inf)
    for b in range(0, m, k):
        cur = inf
        for t in range(b, b + k):
            x = t - r
            v = src[x] if 0 <= x < n else inf
            cur = v if v < cur else cur
            pad_g[t] = cur
        cur = inf
        for t in range(b + k - 1, b - 1, -1):
            x = t - r
            v = src[x] if 0 <= x < n else inf
            cur = v if v < cur else cur
            pad_h[t] = cur
    for x in range(n):
        # Window [x - r, x + r] is padded [x, x + 2r].
        a = pad_h[x]
        c = pad_g[x + 2 * r]
        dst[x] = a if a < c else c


@numba.njit(cache=True, nogil=True)
def height_above_ground(elevation: np.ndarray, r: int, out: np.ndarray) -> None:
    """out = elevation - (lowest elevation within a (2r+1)^2 window); NaN stays NaN.

    NaN (unknown) cells are ignored by the window. A separable erosion, O(1) per cell.
    """
    h, w = elevation.shape
    k = 2 * r + 1
    inf = np.float32(np.inf)
    tmp = np.empty((h, w), dtype=np.float32)
    m = max(h, w) + 2 * r
    m = ((m + k - 1) // k) * k
    pad_g = np.empty(m, dtype=np.float32)
    pad_h = np.empty(m, dtype=np.float32)
    row = np.empty(w, dtype=np.float32)
    res_row = np.empty(w, dtype=np.float32)
    for i in range(h):
        for j in range(w):
            v = elevation[i, j]
            row[j] = inf if math.isnan(v) else v
        _min1d(row, res_row, r, pad_g, pad_h)
        tmp[i, :] = res_row
    colv = np.empty(h, dtype=np.float32)
    res_col = np.empty(h, dtype=np.float32)
    for j in range(w):
        for i in range(h):
            colv[i] = tmp[i, j]
        _min1d(colv, res_col, r, pad_g, pad_h)
        for i in range(h):
            v = elevation[i, j]
            out[i, j] = np.float32(np.nan) if math.isnan(v) else v - res_col[i]
