"""Planning on the costmap: the global costmap, the RRTx planner and the MPPI tracker.

Reads `core.Costmap` and returns plain arrays; no simulator, no model inside."""

from arte.planning.global_map import GlobalCostmap, GlobalMapConfig

__all__ = ["GlobalCostmap", "GlobalMapConfig"]
