"""The ARTE loop (Algorithm 1) and its modes: mean, off, ft, er, mir, eru.

Homes: the loop in `pipeline.arte`, the Off model in `pipeline.offline`, the state file and its
validation in `pipeline.state`, the methods in `pipeline.methods`, the config in
`pipeline.config`.
"""

from arte.pipeline.arte import STAGES, Arte, CycleResult, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.methods import LEARNING_METHODS, METHODS, Method, method
from arte.pipeline.offline import (
    OfflineModel,
    check_bins,
    check_model_state,
    load_offline,
    make_model,
    samples_to_tensors,
    save_offline,
    train_offline,
)

__all__ = [
    "LEARNING_METHODS",
    "METHODS",
    "STAGES",
    "Arte",
    "ArteConfig",
    "CycleResult",
    "Method",
    "OfflineModel",
    "check_bins",
    "check_model_state",
    "configure_threads",
    "load_offline",
    "make_model",
    "method",
    "samples_to_tensors",
    "save_offline",
    "train_offline",
]
