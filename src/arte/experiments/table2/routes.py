"""Which route a drive took and what each costmap says the routes cost (the envs' bands)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.types import Pose
from arte.experiments.table2.records import Route

ROUTE_BANDS = (
    ("north", 7.0, math.inf),
    ("north of the road", 3.0, 7.0),
    ("road", -3.0, 3.0),
    ("south of the road", -7.0, -3.0),
    ("south", -math.inf, -7.0),
)
"""A drive's route is where its middle stretch (|x| <= 10 m, world) keeps to, by the median y:
the road's band (|y| <= 3 m, envs.py's centre band), the detour bands (|y| >= 7 m, around
y = ±10 m), or the ground between them, beside the road."""

BAND_RECTS = {
    "north": (-13.0, 8.5, 13.0, 11.5),
    "north of the road": (-13.0, 3.5, 13.0, 6.5),
    "direct": (-13.0, -1.5, 13.0, 1.5),
    "south of the road": (-13.0, -6.5, 13.0, -3.5),
    "south": (-13.0, -11.5, 13.0, -8.5),
}
"""World (x0, y0, x1, y1) of each route's straight middle stretch, 3 m wide (envs.py): the
road ("direct"), the detour bands (y = ±10 m), and the strips beside the road (y = ±5 m, 3.5-6.5
m off its centre line: env1's Oracle drives there, on firm ground). Records written before the
strips were added have only "north", "direct" and "south"."""
ROAD = "direct"
DETOURS = ("north", "south")
BESIDE_ROAD = ("north of the road", "south of the road")
"""The `BAND_RECTS` names of the road, the two detour bands and the two strips beside the road."""


ROAD_LINE = ((-18.0, 0.0), (18.0, 0.0))
"""World polyline of the road from the start to the goal (envs.py's "direct" route, a trail
that the rock fields keep clear of)."""


def route_costs(
    cm: Costmap, odom_to_world: Pose, driven_odom: npt.ArrayLike | None = None
) -> dict[str, float | str]:
    """What a costmap `cm` (odometry frame) says of the routes, by the planner's functional
    ∫ (1 + w·c) ds (`planning.path_cost`, `PlannerConfig`'s defaults: the unknown rule, the
    inflation): "driven", the driven path (`driven_odom`, odometry frame); "road", the road's
    straight line; "optimum", the grid optimum from the road's start to its goal
    (`planning.grid_path`) and "optimum_band", where that optimum keeps to (`route_band`). inf
    where a path crosses a lethal or inscribed cell or leaves the map; no optimum: inf, "none"."""
    from arte.planning.field import CostField, PlannerConfig, path_cost
    from arte.planning.grid import grid_path

    field = CostField.from_costmap(cm, PlannerConfig())
    inv = odom_to_world.inverse()
    road = inv.transform_points(np.column_stack([np.asarray(ROAD_LINE), np.zeros(2)]))[:, :2]
    out: dict[str, float | str] = {}
    if driven_odom is not None:
        d = np.asarray(driven_odom, np.float64).reshape(-1, 2)
        out["driven"] = path_cost(field, d[:: max(1, len(d) // 400)]) if len(d) >= 2 else math.inf
    out["road"] = path_cost(field, road)
    try:
        best = grid_path(field, (float(road[0, 0]), float(road[0, 1])),
                         (float(road[1, 0]), float(road[1, 1])))  # fmt: skip
    except InputError:
        best = None
    if best is None or len(best.path) < 2:
        out["optimum"], out["optimum_band"] = math.inf, "none"
    else:
        w = odom_to_world.transform_points(np.column_stack([best.path, np.zeros(len(best.path))]))
        out["optimum"] = float(best.cost)
        out["optimum_band"] = route_band(w[:, :2]).band
    return out


def band_of(median_y_m: float) -> str:
    """The `ROUTE_BANDS` name of a median y."""
    for name, lo, hi in ROUTE_BANDS:
        if lo <= median_y_m <= hi:
            return name
    return "none"


def band_costs(cm: Costmap, odom_to_world: Pose) -> dict[str, float | None]:
    """Mean cost of costmap `cm` (odometry frame) over the known, non-lethal cells of each
    band of `BAND_RECTS` (None where it knows none): where the routes differ, what each
    costmap says they cost."""
    gx, gy = cm.spec.cell_centers()
    w = odom_to_world.transform_points(np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)]))
    ok = (~cm.unknown & ~cm.lethal).ravel()
    cost = cm.cost.ravel()
    out: dict[str, float | None] = {}
    for band, (x0, y0, x1, y1) in BAND_RECTS.items():
        m = ok & (w[:, 0] >= x0) & (w[:, 0] <= x1) & (w[:, 1] >= y0) & (w[:, 1] <= y1)
        out[band] = round(float(cost[m].mean()), 4) if m.any() else None
    return out


def route_band(true_xy: npt.ArrayLike) -> Route:
    """The route of a (N, 2) world trajectory: its band and median y over the middle stretch
    (band "none", no median: it never reached the middle stretch)."""
    xy = np.asarray(true_xy, np.float64).reshape(-1, 2)
    mid = xy[np.abs(xy[:, 0]) <= 10.0] if xy.size else xy
    if not mid.size:
        return Route("none", None)
    y = float(np.median(mid[:, 1]))
    return Route(band_of(y), round(y, 3))


def band(route: Route | None) -> str:
    """The `ROUTE_BANDS` name of a stored route (recomputed from its median y: records written
    before the bands had their present names keep their numbers); "none" for a record from
    before routes."""
    if route is None:
        return "none"
    return band_of(route.median_y_m) if route.median_y_m is not None else route.band


__all__ = [
    "BAND_RECTS",
    "BESIDE_ROAD",
    "DETOURS",
    "ROAD",
    "ROUTE_BANDS",
    "band",
    "band_costs",
    "band_of",
    "route_band",
]
