"""Planning on the costmap: the MPPI path tracker (`arte.planning.mppi`)."""

from arte.planning.mppi import MPPIConfig, MPPITracker

__all__ = ["MPPIConfig", "MPPITracker"]
