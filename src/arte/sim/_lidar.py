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
