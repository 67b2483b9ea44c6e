"""Planning on the costmap: the shared cost functional, a grid reference and RRTx.

Reads `arte.core.Costmap` only (never the builders) and returns plain numpy arrays."""

from arte.planning.field import CostField, PlannerConfig, path_cost
from arte.planning.grid import GridPath, grid_path
from arte.planning.rrtx import RRTx

__all__ = ["CostField", "GridPath", "PlannerConfig", "RRTx", "grid_path", "path_cost"]
