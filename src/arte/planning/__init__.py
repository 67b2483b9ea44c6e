"""Planning on the costmap: the global costmap, the shared cost functional, a grid reference,
the RRTx planner, the MPPI tracker and the navigator that runs them in a loop.

Reads `arte.core.Costmap` only (never the builders) and returns plain numpy arrays. The tracker
(and the navigator) need torch; they are imported on first use (`arte.planning.MPPITracker`,
`arte.planning.Navigator`), so that the planner alone stays torch-free."""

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
    "LoopConfig",
    "MPPIConfig",
    "MPPITracker",
    "Navigator",
    "PlannerConfig",
    "RRTx",
    "RecoveryConfig",
    "grid_path",
    "path_cost",
]


def __getattr__(name: str) -> Any:
    if name in ("MPPIConfig", "MPPITracker"):
        from arte.planning import mppi

        return getattr(mppi, name)
    if name in ("LoopConfig", "Navigator", "RecoveryConfig"):
        from arte.planning import navigator

        return getattr(navigator, name)
    raise AttributeError(f"module 'arte.planning' has no attribute {name!r}")
