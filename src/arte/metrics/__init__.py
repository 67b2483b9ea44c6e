"""Ride metrics from an IMU log: the perceived motion intensity (PMI) of the paper's Table II."""

from arte.metrics.pmi import (
    COMPONENTS,
    PMIConfig,
    PMIScores,
    component_signals,
    pmi_max,
    pmi_scores,
    pmi_top,
    top_mean,
)

__all__ = [
    "COMPONENTS",
    "PMIConfig",
    "PMIScores",
    "component_signals",
    "pmi_max",
    "pmi_scores",
    "pmi_top",
    "top_mean",
]
