"""The error classes of ARTE: one base, one subclass per kind of failure.

Messages name the offending value. Bad *sensor data* (NaN points, late IMU samples) is not an
error: it is dropped and counted by the component that receives it.
"""

from __future__ import annotations


class ArteError(Exception):
    """Base class of every error ARTE raises on purpose."""


class InputError(ArteError, ValueError):
    """An argument has the wrong shape, dtype, type or value (a caller's mistake)."""


class ConfigError(ArteError, ValueError):
    """A configuration field is out of range or inconsistent with another."""


class CheckpointError(ArteError):
    """A checkpoint cannot be read: truncated, not ours, from another version, or unsafe."""


class DatasetError(ArteError):
    """A dataset file is missing or does not have the expected format."""


class SimulationError(ArteError):
    """The simulator cannot continue (unknown environment, unstable physics)."""


class DependencyError(ArteError, ImportError):
    """An optional dependency (ROS, Ray, MuJoCo, ...) is missing; the message says what to install."""
