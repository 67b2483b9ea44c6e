"""Online continual learning, generic over tensors and labels (no terrain here).

Reservoir memory (eq. 2), MIR retrieval (eq. 1), and the learners FineTune, ER, MIR, ERU
(Algorithm 1's loss) and Offline behind one interface (`observe`, `predict_proba`,
`state_dict`), one-file checkpoints, and the models: the RTE model Π_θ (fully convolutional
patch classifier) and Reduced ResNet18. See docs/learning.md.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from arte.learning.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
    from arte.learning.config import OCLConfig, OfflineConfig
    from arte.learning.learners import (
        ER,
        ERU,
        MIR,
        ONLINE_LEARNERS,
        FineTune,
        Learner,
        Offline,
        OnlineLearner,
        channels_last_safe,
        eru_penalty,
        make_learner,
        mean_entropy,
    )
    from arte.learning.memory import ReservoirMemory
    from arte.learning.models import ReducedResNet18, RTEModel
    from arte.learning.records import StepStats
    from arte.learning.retrieval import mir_scores, mir_select, virtual_parameters

# The names below load on first use (PEP 562), so that `arte.learning.config` (torch-free)
# imports without torch: the CLI's help and its refusals of bad input answer in a second.
_HOME = {
    "load_checkpoint": "checkpoint", "read_checkpoint": "checkpoint",
    "save_checkpoint": "checkpoint", "OCLConfig": "config", "OfflineConfig": "config",
    "ER": "learners", "ERU": "learners", "MIR": "learners", "ONLINE_LEARNERS": "learners",
    "FineTune": "learners", "Learner": "learners", "Offline": "learners",
    "OnlineLearner": "learners", "channels_last_safe": "learners", "eru_penalty": "learners",
    "make_learner": "learners", "mean_entropy": "learners", "ReservoirMemory": "memory",
    "ReducedResNet18": "models", "RTEModel": "models", "StepStats": "records",
    "mir_scores": "retrieval", "mir_select": "retrieval", "virtual_parameters": "retrieval",
}  # fmt: skip


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'arte.learning' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"arte.learning.{home}"), name)
    globals()[name] = value
    return value


__all__ = [
    "ER",
    "ERU",
    "MIR",
    "ONLINE_LEARNERS",
    "FineTune",
    "Learner",
    "OCLConfig",
    "Offline",
    "OfflineConfig",
    "OnlineLearner",
    "RTEModel",
    "ReducedResNet18",
    "ReservoirMemory",
    "StepStats",
    "channels_last_safe",
    "eru_penalty",
    "load_checkpoint",
    "make_learner",
    "mean_entropy",
    "mir_scores",
    "mir_select",
    "read_checkpoint",
    "save_checkpoint",
    "virtual_parameters",
]
