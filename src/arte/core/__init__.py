"""Core types, errors and small shared helpers. Depends on numpy only."""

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
