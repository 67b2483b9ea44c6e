"""Core types, errors and small shared helpers. Depends on numpy; torch and numba are imported
only inside the few functions that need them (`core.io`'s torch files, `core.threads`)."""

from arte.core.costmap import OCC_LETHAL, OCC_UNKNOWN, Costmap
from arte.core.errors import (
    ArteError,
    CheckpointError,
    ConfigError,
    DatasetError,
    DependencyError,
    InputError,
    SimulationError,
)
from arte.core.io import atomic_write_bytes, atomic_write_text
from arte.core.poses import PoseBuffer
from arte.core.robot import RobotGeometry
from arte.core.types import CellIndex, GridSpec, ImuBatch, PointCloud, Pose, quat_from_rpy
from arte.core.world import RobotModel, StepOutput, TerrainTruth, World

__all__ = [
    "OCC_LETHAL",
    "OCC_UNKNOWN",
    "ArteError",
    "CellIndex",
    "CheckpointError",
    "ConfigError",
    "Costmap",
    "DatasetError",
    "DependencyError",
    "GridSpec",
    "ImuBatch",
    "InputError",
    "PointCloud",
    "Pose",
    "PoseBuffer",
    "RobotGeometry",
    "RobotModel",
    "SimulationError",
    "StepOutput",
    "TerrainTruth",
    "World",
    "atomic_write_bytes",
    "atomic_write_text",
    "quat_from_rpy",
]
