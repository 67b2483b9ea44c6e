"""Online continual learning, generic over tensors and labels (no terrain here).

Reservoir memory (eq. 2), MIR retrieval (eq. 1), and the learners FineTune, ER, MIR, ERU
(Algorithm 1's loss) and Offline behind one interface (`observe`, `predict_proba`,
`state_dict`), one-file checkpoints, and the models: the RTE model Π_θ (fully convolutional
patch classifier) and Reduced ResNet18. See docs/learning.md.
"""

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
