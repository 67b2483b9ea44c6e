"""The ARTE loop (Algorithm 1) and its modes: mean, off, ft, er, mir, eru."""

from arte.pipeline.arte import (
    STAGES,
    Arte,
    CycleResult,
    OfflineModel,
    make_model,
    samples_to_tensors,
    train_offline,
)
from arte.pipeline.config import LEARNING_METHODS, METHODS, ArteConfig
from arte.pipeline.state import load_offline, save_offline

__all__ = [
    "LEARNING_METHODS",
    "METHODS",
    "STAGES",
    "Arte",
    "ArteConfig",
    "CycleResult",
    "OfflineModel",
    "load_offline",
    "make_model",
    "samples_to_tensors",
    "save_offline",
    "train_offline",
]
