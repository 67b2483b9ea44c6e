"""Numba kernel of the cost functional: the exact integral of a per-cell cost along a segment.

Grid coordinates: fx = (x - ox) / res is the column, fy = (y - oy) / res the row (as `GridSpec`).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def segment_cost(
    unit: np.ndarray, ox: float, oy: float, res: float, x0: float, y0: float, x1: float, y1: float
) -> float:
    """∫ unit(cell(s)) ds along the segment (x0, y0) -> (x1, y1), in metres × unit cost.

    `unit` (H, W) float64 is 1 + w·c per cell, inf where invalid. The segment is walked cell by
    cell (Amanatides & Woo): every cell it crosses contributes its exact length, so no cell it
    clips is missed. Where it passes exactly through a cell corner, the two cells beside the
    corner are touched with zero length and must be valid too. inf if an endpoint lies off the
    map or any touched cell is invalid.
    """
    h, w = unit.shape
    fx0 = (x0 - ox) / res
    fy0 = (y0 - oy) / res
    fx1 = (x1 - ox) / res
    fy1 = (y1 - oy) / res
    if not (0.0 <= fx0 < w and 0.0 <= fy0 < h and 0.0 <= fx1 < w and 0.0 <= fy1 < h):
        return math.inf
    j = int(fx0)
    i = int(fy0)
    j1 = int(fx1)
    i1 = int(fy1)
    length = math.hypot(x1 - x0, y1 - y0)
    dxg = fx1 - fx0
    dyg = fy1 - fy0
    if dxg > 0.0:
        sx = 1
        tdx = 1.0 / dxg
        tmx = (j + 1 - fx0) / dxg
    elif dxg < 0.0:
        sx = -1
        tdx = -1.0 / dxg
        tmx = (fx0 - j) / -dxg
    else:
        sx = 0
        tdx = math.inf
        tmx = math.inf
    if dyg > 0.0:
        sy = 1
        tdy = 1.0 / dyg
        tmy = (i + 1 - fy0) / dyg
    elif dyg < 0.0:
        sy = -1
        tdy = -1.0 / dyg
        tmy = (fy0 - i) / -dyg
    else:
        sy = 0
        tdy = math.inf
        tmy = math.inf
    t = 0.0
    total = 0.0
    for _ in range(4 * (h + w)):
        u = unit[i, j]
        if not u < math.inf:
            return math.inf
        if i == i1 and j == j1:
            total += (1.0 - t) * u
            break
        tn = tmx if tmx < tmy else tmy
        if tn > 1.0:
            tn = 1.0
        total += (tn - t) * u
        if tn >= 1.0:
            break
        t = tn
        if tmx < tmy:
            j += sx
            tmx += tdx
        elif tmy < tmx:
            i += sy
            tmy += tdy
        else:
            # exactly through a corner: the two side cells are touched with zero length
            if not (0 <= j + sx < w and 0 <= i + sy < h):
                return math.inf
            if not (unit[i, j + sx] < math.inf and unit[i + sy, j] < math.inf):
                return math.inf
            j += sx
            i += sy
            tmx += tdx
            tmy += tdy
        if not (0 <= i < h and 0 <= j < w):
            return math.inf
    return total * length


@numba.njit(cache=True, nogil=True)
def polyline_cost(unit: np.ndarray, ox: float, oy: float, res: float, pts: np.ndarray) -> float:
    """Sum of `segment_cost` over the consecutive vertices of `pts` (N, 2) float64."""
    n = pts.shape[0]
    if n == 0:
        return math.inf
    total = segment_cost(unit, ox, oy, res, pts[0, 0], pts[0, 1], pts[0, 0], pts[0, 1])
    for k in range(n - 1):
        total += segment_cost(unit, ox, oy, res, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1])
        if not total < math.inf:
            return math.inf
    return total


@numba.njit(cache=True, nogil=True)
def lethal_distance(lethal: np.ndarray, reach: int) -> np.ndarray:
    """(H, W) float64 distance in cells from each cell centre to the nearest lethal cell centre,
    exact up to `reach` cells and inf beyond (0 on lethal cells).

    Stamps a disc of radius `reach` around every lethal cell with a non-lethal 4-neighbour: the
    lethal cell nearest a free cell always has one (a step from an interior lethal cell toward
    the free cell reaches a nearer lethal cell), so interior cells need no stamp. Cost: the
    obstacles' edge cells × the disc, a few ms where a full distance transform of a 600 × 600
    map takes 50."""
    h, w = lethal.shape
    d2 = np.full((h, w), np.inf)
    r2 = reach * reach
    for i in range(h):
        for j in range(w):
            if not lethal[i, j]:
                continue
            d2[i, j] = 0.0
            edge = (
                (i > 0 and not lethal[i - 1, j])
                or (i < h - 1 and not lethal[i + 1, j])
                or (j > 0 and not lethal[i, j - 1])
                or (j < w - 1 and not lethal[i, j + 1])
            )
            if not edge:
                continue
            for di in range(-reach, reach + 1):
                ii = i + di
                if ii < 0 or ii >= h:
                    continue
                for dj in range(-reach, reach + 1):
                    jj = j + dj
                    if jj < 0 or jj >= w:
                        continue
                    q = di * di + dj * dj
                    if q <= r2 and q < d2[ii, jj]:
                        d2[ii, jj] = q
    return np.sqrt(d2)


@numba.njit(cache=True, nogil=True)
def inside_polygon(xs: np.ndarray, ys: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) whether each point (xs[k], ys[k]) lies inside the closed polygon (M, 2) (even-odd
    rule; points on an edge may go either way)."""
    n = xs.shape[0]
    m = poly.shape[0]
    out = np.zeros(n, np.bool_)
    for k in range(n):
        x = xs[k]
        y = ys[k]
        inside = False
        j = m - 1
        for i in range(m):
            xi, yi = poly[i, 0], poly[i, 1]
            xj, yj = poly[j, 0], poly[j, 1]
            if (yi > y) != (yj > y):
                xc = xi + (y - yi) * (xj - xi) / (yj - yi)
                if x < xc:
                    inside = not inside
            j = i
        out[k] = inside
    return out
