"""Planning on the costmap: the global costmap, the shared cost functional, a grid reference,
the RRTx planner and the MPPI tracker.

Reads `arte.core.Costmap` only (never the builders) and returns plain numpy arrays. The tracker
needs torch; it is imported on first use (`arte.planning.MPPITracker`), so that the planner
alone stays torch-free."""

from typing import Any

from arte.planning.field import CostField, PlannerConfig, path_cost
from arte.planning.global_map import GlobalCostmap, GlobalMapConfig
from arte.planning.grid import GridPath, grid_path
from arte.planning.rrtx import RRTx

__all__ = [
    "CostField",
    "GlobalCostmap",
    "GlobalMapConfig",
    "GridPath",
    "MPPIConfig",
    "MPPITracker",
    "PlannerConfig",
    "RRTx",
    "grid_path",
    "path_cost",
]


def __getattr__(name: str) -> Any:
    if name in ("MPPIConfig", "MPPITracker"):
        from arte.planning import mppi

        return getattr(mppi, name)
    raise AttributeError(f"module 'arte.planning' has no attribute {name!r}")
