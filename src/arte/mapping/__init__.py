"""The LiDAR grid world: a rolling grid map, its layers, the nature cost C_n and the constraint map.

Depends on `arte.core` only (numpy, numba, scipy).
"""

from arte.mapping.config import GridMapConfig
from arte.mapping.gridmap import (
    LAYER_NAMES,
    GridMap,
    InsertStats,
    MapLayers,
    constraint_mask,
    height_above_ground,
    nature_cost,
    plane_fit,
)

__all__ = [
    "LAYER_NAMES",
    "GridMap",
    "GridMapConfig",
    "InsertStats",
    "MapLayers",
    "constraint_mask",
    "height_above_ground",
    "nature_cost",
    "plane_fit",
]
