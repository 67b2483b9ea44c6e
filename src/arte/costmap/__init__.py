"""The traversability costmap: its type (here) and, from the ARTE loop on, dense inference of C_r."""

from arte.costmap.types import OCC_LETHAL, OCC_UNKNOWN, Costmap

__all__ = ["OCC_LETHAL", "OCC_UNKNOWN", "Costmap"]
