"""The ARTE loop (Algorithm 1) and its modes: mean, off, ft, er, mir, eru."""

from arte.pipeline.arte import (
    STAGES,
    Arte,
    CycleResult,
    OfflineModel,
    configure_threads,
    load_offline,
    make_model,
    samples_to_tensors,
    save_offline,
    train_offline,
)
from arte.pipeline.config import LEARNING_METHODS, METHODS, ArteConfig

__all__ = [
    "LEARNING_METHODS",
    "METHODS",
    "STAGES",
    "Arte",
    "ArteConfig",
    "CycleResult",
    "OfflineModel",
    "configure_threads",
    "load_offline",
    "make_model",
    "samples_to_tensors",
    "save_offline",
    "train_offline",
]
