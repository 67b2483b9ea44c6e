"""Conservative ray culling for the LiDAR (numba).

MuJoCo's ray-mesh test walks every BVH node along a ray's whole length, with no early exit, so
a ray that cannot hit anything costs as much as one that hits. These kernels decide, from
coarse max-pooled height grids (an upper bound of the geometry), which rays *may* hit; only
those are cast by MuJoCo against the ray-only meshes. A culled ray could not have hit: the
grids bound the meshes from above and are grown by one cell.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage


def pooled_top(height: np.ndarray, res: float, cell: float) -> np.ndarray:
    """Max of `height` (rows, cols; -inf allowed) over cells of `cell` metres, grown by 1 cell."""
    k = max(1, round(cell / res))
    rows = -(-height.shape[0] // k) * k
    cols = -(-height.shape[1] // k) * k
    pad = np.full((rows, cols), -np.inf)
    pad[: height.shape[0], : height.shape[1]] = height
    pooled = pad.reshape(rows // k, k, cols // k, k).max(axis=(1, 3))
    return ndimage.maximum_filter(pooled, size=3, mode="nearest")


@numba.njit(cache=True)
def may_hit(
    origin: np.ndarray,
    vec: np.ndarray,
    t_max: np.ndarray,
    top: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    t_min: float,
    out: np.ndarray,
) -> None:
    """out[i] = whether ray i (unit vec[i]) passes at or under `top` for some t in
    [t_min, t_max[i]]. `top` (rows, cols) covers cells of `cell` metres from (x0, y0); outside
    it the ray is taken to hit nothing."""
    rows, cols = top.shape
    step = 0.5 * cell
    for i in range(vec.shape[0]):
        vx, vy, vz = vec[i, 0], vec[i, 1], vec[i, 2]
        out[i] = False
        t_end = t_max[i]
        horiz = math.sqrt(vx * vx + vy * vy)
        # sample the ray every half cell of horizontal travel (or every half cell of length)
        dt = step / horiz if horiz > 1e-6 else step
        t = t_min
        while t <= t_end + dt:
            tt = min(t, t_end)
            c = int(math.floor((origin[0] + tt * vx - x0) / cell))
            r = int(math.floor((origin[1] + tt * vy - y0) / cell))
            if r < 0 or c < 0 or r >= rows or c >= cols:
                break
            z = origin[2] + tt * vz
            # the ray may dip below this cell's top anywhere within one step
            if z - abs(vz) * dt <= top[r, c]:
                out[i] = True
                break
            t += dt


# --------------------------------------------------------------------------------------------
# An exact, ordered ray caster for the LiDAR's ray-only geometry (the same triangles as the
# MuJoCo meshes of model.py), with early exit at the first hit. Tests check it against
# mujoco.mj_multiRay on those meshes.


@numba.njit(cache=True, inline="always")
def _ray_triangle(
    ox: float, oy: float, oz: float, vx: float, vy: float, vz: float,
    ax: float, ay: float, az: float, bx: float, by: float, bz: float,
    cx: float, cy: float, cz: float,
) -> float:  # fmt: skip
    """Möller-Trumbore; distance >= 0 along the ray, or -1."""
    e1x, e1y, e1z = bx - ax, by - ay, bz - az
    e2x, e2y, e2z = cx - ax, cy - ay, cz - az
    px, py, pz = vy * e2z - vz * e2y, vz * e2x - vx * e2z, vx * e2y - vy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-12:
        return -1.0
    inv = 1.0 / det
    tx, ty, tz = ox - ax, oy - ay, oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return -1.0
    qx, qy, qz = ty * e1z - tz * e1y, tz * e1x - tx * e1z, tx * e1y - ty * e1x
    w = (vx * qx + vy * qy + vz * qz) * inv
    if w < 0.0 or u + w > 1.0:
        return -1.0
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t >= 0.0 else -1.0


@numba.njit(cache=True)
def cast_surface(
    origin: np.ndarray,
    vec: np.ndarray,
    z: np.ndarray,
    x0: float,
    y0: float,
    res: float,
    cell_max: np.ndarray,
    t_max: float,
    dist: np.ndarray,
) -> None:
    """Nearest hit of each ray with the triangulated grid surface `z` (rows, cols), nodes at
    (x0 + c * res, y0 + r * res), each cell split into triangles (a, b, c) and (a, c, d) with
    a = (r, c), b = (r, c + 1), c = (r + 1, c + 1), d = (r + 1, c). `cell_max` (rows-1, cols-1):
    highest node of each cell. dist[i] = distance, or inf when nothing is hit within t_max."""
    rows, cols = z.shape
    ox, oy, oz = origin[0], origin[1], origin[2]
    zmax = cell_max.max()
    for i in range(vec.shape[0]):
        vx, vy, vz = vec[i, 0], vec[i, 1], vec[i, 2]
        dist[i] = np.inf
        c = int(math.floor((ox - x0) / res))
        r = int(math.floor((oy - y0) / res))
        if r < 0 or c < 0 or r >= rows - 1 or c >= cols - 1:
            continue
        step_c = 1 if vx > 0 else -1
        step_r = 1 if vy > 0 else -1
        big = 1e30
        if abs(vx) > 1e-12:
            nx = x0 + (c + (1 if vx > 0 else 0)) * res
            t_next_x = (nx - ox) / vx
            dt_x = res / abs(vx)
        else:
            t_next_x, dt_x = big, big
        if abs(vy) > 1e-12:
            ny = y0 + (r + (1 if vy > 0 else 0)) * res
            t_next_y = (ny - oy) / vy
            dt_y = res / abs(vy)
        else:
            t_next_y, dt_y = big, big
        t_in = 0.0
        while t_in <= t_max:
            t_out = min(t_next_x, t_next_y, t_max)
            z_low = oz + min(t_in * vz, t_out * vz)
            if z_low <= cell_max[r, c] + 1e-9:
                ax, ay = x0 + c * res, y0 + r * res
                bx, by = ax + res, ay + res
                za, zb, zc, zd = z[r, c], z[r, c + 1], z[r + 1, c + 1], z[r + 1, c]
                best = -1.0
                t1 = _ray_triangle(ox, oy, oz, vx, vy, vz, ax, ay, za, bx, ay, zb, bx, by, zc)
                if t1 >= 0.0:
                    best = t1
                t2 = _ray_triangle(ox, oy, oz, vx, vy, vz, ax, ay, za, bx, by, zc, ax, by, zd)
                if t2 >= 0.0 and (best < 0.0 or t2 < best):
                    best = t2
                if best >= 0.0:
                    if best <= t_max:
                        dist[i] = best
                    break
            if vz >= 0.0 and oz + t_out * vz > zmax:
                break
            if t_next_x < t_next_y:
                c += step_c
                t_in = t_next_x
                t_next_x += dt_x
            else:
                r += step_r
                t_in = t_next_y
                t_next_y += dt_y
            if r < 0 or c < 0 or r >= rows - 1 or c >= cols - 1:
                break


@numba.njit(cache=True, inline="always")
def _ray_octahedron(
    ox: float, oy: float, oz: float, vx: float, vy: float, vz: float,
    cx: float, cy: float, cz: float, s: float,
) -> float:  # fmt: skip
    """Ray vs the octahedron |x-cx| + |y-cy| + |z-cz| <= s: entry distance (exit distance
    when the origin is inside, as a ray meets a closed mesh's faces), or -1."""
    t0 = -1e30
    t1 = 1e30
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            for sz in (-1.0, 1.0):
                a = sx * vx + sy * vy + sz * vz
                b = s - (sx * (ox - cx) + sy * (oy - cy) + sz * (oz - cz))
                if abs(a) < 1e-15:
                    if b < 0.0:
                        return -1.0
                elif a > 0.0:
                    t1 = min(t1, b / a)
                else:
                    t0 = max(t0, b / a)
    if t0 > t1 or t1 < 0.0:
        return -1.0
    return t0 if t0 >= 0.0 else t1


@numba.njit(cache=True)
def cast_tufts(
    origin: np.ndarray,
    vec: np.ndarray,
    tufts: np.ndarray,
    cell_start: np.ndarray,
    cell_items: np.ndarray,
    rows: int,
    cols: int,
    x0: float,
    y0: float,
    cell: float,
    cell_top: np.ndarray,
    t_max: np.ndarray,
    dist: np.ndarray,
) -> None:
    """Nearest hit of each ray with the tufts (T, 4: x, y, z, half-size), bucketed in a grid of
    `cell` metres from (x0, y0) (CSR: the tufts of cell k are cell_items[cell_start[k] :
    cell_start[k + 1]]; `cell_top`: highest tuft point per cell). Rays stop at t_max[i];
    dist[i] = distance, or inf."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    for i in range(vec.shape[0]):
        vx, vy, vz = vec[i, 0], vec[i, 1], vec[i, 2]
        dist[i] = np.inf
        c = int(math.floor((ox - x0) / cell))
        r = int(math.floor((oy - y0) / cell))
        if r < 0 or c < 0 or r >= rows or c >= cols:
            continue
        step_c = 1 if vx > 0 else -1
        step_r = 1 if vy > 0 else -1
        big = 1e30
        if abs(vx) > 1e-12:
            t_next_x = (x0 + (c + (1 if vx > 0 else 0)) * cell - ox) / vx
            dt_x = cell / abs(vx)
        else:
            t_next_x, dt_x = big, big
        if abs(vy) > 1e-12:
            t_next_y = (y0 + (r + (1 if vy > 0 else 0)) * cell - oy) / vy
            dt_y = cell / abs(vy)
        else:
            t_next_y, dt_y = big, big
        best = np.inf
        t_in = 0.0
        tm = t_max[i]
        while t_in <= tm and t_in <= best:
            t_out = min(t_next_x, t_next_y)
            k = r * cols + c
            if oz + min(t_in * vz, t_out * vz) <= cell_top[r, c]:
                for j in range(cell_start[k], cell_start[k + 1]):
                    q = cell_items[j]
                    t = _ray_octahedron(
                        ox, oy, oz, vx, vy, vz, tufts[q, 0], tufts[q, 1], tufts[q, 2], tufts[q, 3]
                    )
                    if t >= 0.0 and t < best:
                        best = t
            if t_next_x < t_next_y:
                c += step_c
                t_in = t_next_x
                t_next_x += dt_x
            else:
                r += step_r
                t_in = t_next_y
                t_next_y += dt_y
            if r < 0 or c < 0 or r >= rows or c >= cols:
                break
        if best <= tm:
            dist[i] = best


def bucket_tufts(
    tufts: np.ndarray, x0: float, y0: float, cell: float, rows: int, cols: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR buckets of the tufts by every grid cell their footprint overlaps, and the highest
    tuft point per cell (-inf where empty)."""
    keys: list[np.ndarray] = []
    items: list[np.ndarray] = []
    idx = np.arange(len(tufts))
    c_lo = np.floor((tufts[:, 0] - tufts[:, 3] - x0) / cell).astype(np.int64)
    c_hi = np.floor((tufts[:, 0] + tufts[:, 3] - x0) / cell).astype(np.int64)
    r_lo = np.floor((tufts[:, 1] - tufts[:, 3] - y0) / cell).astype(np.int64)
    r_hi = np.floor((tufts[:, 1] + tufts[:, 3] - y0) / cell).astype(np.int64)
    for dr in range(int((r_hi - r_lo).max(initial=0)) + 1):
        for dc in range(int((c_hi - c_lo).max(initial=0)) + 1):
            rr, cc = r_lo + dr, c_lo + dc
            ok = (rr <= r_hi) & (cc <= c_hi) & (rr >= 0) & (cc >= 0) & (rr < rows) & (cc < cols)
            keys.append(rr[ok] * cols + cc[ok])
            items.append(idx[ok])
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    item = np.concatenate(items) if items else np.zeros(0, np.int64)
    order = np.argsort(key, kind="stable")
    key, item = key[order], item[order]
    start = np.searchsorted(key, np.arange(rows * cols + 1)).astype(np.int64)
    top = np.full(rows * cols, -np.inf)
    np.maximum.at(top, key, tufts[item, 2] + tufts[item, 3])
    return start, item.astype(np.int64), top.reshape(rows, cols)
