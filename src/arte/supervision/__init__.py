"""Self-supervision: C_r from the IMU, wheel patches of C_n, and the stream pairing generator.

Depends on `arte.core` only: the mapping layer hands it C_n snapshots as arrays.
"""

from arte.supervision.cost import CostBins, FeltCostConfig, felt_cost
from arte.supervision.generator import (
    DROP_REASONS,
    Sample,
    SampleGenerator,
    SupervisionConfig,
    View,
)
from arte.supervision.patches import MapHistory, MapSnapshot, cut_wheel_patch

__all__ = [
    "DROP_REASONS",
    "CostBins",
    "FeltCostConfig",
    "MapHistory",
    "MapSnapshot",
    "Sample",
    "SampleGenerator",
    "SupervisionConfig",
    "View",
    "cut_wheel_patch",
    "felt_cost",
]
