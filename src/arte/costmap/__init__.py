"""The traversability costmap: its type, the rule-based Mean costmap and the learned one.

`Costmap` (numpy only) lives in `arte.core` (the planning layer reads it without this package)
and is re-exported here; `mean_costmap` and `model_costmap` import
torch when first used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from arte.core.costmap import OCC_LETHAL, OCC_UNKNOWN, Costmap

if TYPE_CHECKING:
    from arte.costmap.build import CostmapConfig, costmap_spec, mean_costmap, model_costmap

__all__ = [
    "OCC_LETHAL",
    "OCC_UNKNOWN",
    "Costmap",
    "CostmapConfig",
    "costmap_spec",
    "mean_costmap",
    "model_costmap",
]


def __getattr__(name: str) -> Any:
    if name in ("CostmapConfig", "costmap_spec", "mean_costmap", "model_costmap"):
        from arte.costmap import build

        return getattr(build, name)
    raise AttributeError(name)
