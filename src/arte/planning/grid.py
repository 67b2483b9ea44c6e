"""The grid reference: the optimal 8-connected path over cell centres (scipy's Dijkstra).

Edge cost between neighbouring cell centres a, b: |ab| × (1 + w·(c_a + c_b) / 2), the trapezoid
rule of the functional (exactly what `path_cost` gives for such an edge). A diagonal move needs
both cells beside it valid (no corner cutting). One Dijkstra from the goal cell gives the cost
to the goal from every cell.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from arte.core.types import F64
from arte.planning.field import CostField, path_cost


class GridPath(NamedTuple):
    """The grid optimum from a start cell to the goal cell.

    Attributes:
        path: (N, 2) world (x, y) of the cell centres, start cell first; (0, 2) if none.
        cost: `path_cost` of `path` (inf if none).
        graph_cost: the Dijkstra cost (equal to `cost` up to rounding).
        cost_to_goal: (H, W) float64 graph cost from every cell to the goal (inf: unreachable).
    """

    path: F64
    cost: float
    graph_cost: float
    cost_to_goal: F64


def _graph(field: CostField) -> coo_matrix:
    h, w = field.spec.shape
    res = field.spec.resolution_m
    unit = field.unit
    ok = np.isfinite(unit)
    idx = np.arange(h * w).reshape(h, w)
    rows: list[npt.NDArray[np.int64]] = []
    cols: list[npt.NDArray[np.int64]] = []
    vals: list[F64] = []
    # (dr, dc) for E, N, NE, NW; the reverse directions come from the undirected graph
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        m = ok[a] & ok[b]
        if dr and dc:  # no corner cutting
            m &= ok[r0 + dr : r1 + dr, c0:c1] & ok[r0:r1, c0 + dc : c1 + dc]
        length = res * np.hypot(dr, dc)
        rows.append(idx[a][m])
        cols.append(idx[b][m])
        vals.append(length * 0.5 * (unit[a][m] + unit[b][m]))
    return coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w)
    )


def grid_path(
    field: CostField, start_xy: tuple[float, float], goal_xy: tuple[float, float]
) -> GridPath:
    """The optimal 8-connected cell path from the start's cell to the goal's cell.

    InputError if the start or the goal is off the map or on an invalid cell; no path: an empty
    path and inf cost."""
    sx, sy = field.check_point("start", start_xy)
    gx, gy = field.check_point("goal", goal_xy)
    h, w = field.spec.shape
    (sr, sc), (gr, gc) = field.spec.world_to_index(np.array([[sx, sy], [gx, gy]]))
    graph = _graph(field).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=int(gr * w + gc), return_predecessors=True)
    start = int(sr * w + sc)
    cost_to_goal = dist.reshape(h, w)
    if not np.isfinite(dist[start]):
        return GridPath(np.zeros((0, 2)), float("inf"), float("inf"), cost_to_goal)
    cells = [start]
    while pred[cells[-1]] >= 0:
        cells.append(int(pred[cells[-1]]))
    flat = np.asarray(cells)
    poly = field.spec.index_to_world(np.stack([flat // w, flat % w], axis=1))
    return GridPath(poly, path_cost(field, poly), float(dist[start]), cost_to_goal)
