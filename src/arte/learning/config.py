"""Configuration of the learners: frozen dataclasses with documented defaults.

Defaults follow Mai et al. (2022), "Online Continual Learning in Image Classification: An
Empirical Survey": plain SGD, learning rate 0.1, incoming batch 10, memory batch 10, MIR scoring
a random subsample of 50 memory examples. λ = 1e-4 and τ = 2 of ERU were chosen on the first
two tasks of MNIST-5k (docs/learning.md); the paper gives no values. The image benchmark runs
with the learning rate tuned there, 0.03.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from arte.core.errors import ConfigError


@dataclass(frozen=True, slots=True)
class OCLConfig:
    """Configuration shared by the online learners (FineTune, ER, MIR, ERU).

    Attributes:
        lr: SGD learning rate (no momentum, no weight decay), also the step size of MIR's
            virtual update. Mai et al. use 0.1.
        memory_capacity: reservoir memory size in examples (unused by FineTune).
        memory_batch: examples retrieved from memory per step (Mai et al.: 10); MIR's top k.
        mir_subsample: random memory examples MIR scores per step (Mai et al.: 50).
        eru_lambda: λ of the ERU loss L = CE + λ·exp(σ/τ)·‖θ‖². λ = 0 makes ERU equal MIR.
        eru_tau: τ of the ERU loss (temperature of the entropy, in nats).
        max_batch: largest incoming batch `observe` accepts (guards against passing a dataset).
        channels_last: keep the model and image batches `(B, C, H, W)` in torch's channels-last
            memory format (about 25 % faster convolutions on CPU; same results up to float
            rounding). Applies only to examples of 3 dimensions.
    """

    lr: float = 0.1
    memory_capacity: int = 1000
    memory_batch: int = 10
    mir_subsample: int = 50
    eru_lambda: float = 1e-4
    eru_tau: float = 2.0
    max_batch: int = 4096
    channels_last: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"lr must be a positive finite number, got {self.lr}")
        if self.memory_capacity < 0:
            raise ConfigError(f"memory_capacity must be >= 0, got {self.memory_capacity}")
        if self.memory_batch < 1:
            raise ConfigError(f"memory_batch must be >= 1, got {self.memory_batch}")
        if self.mir_subsample < self.memory_batch:
            raise ConfigError(
                f"mir_subsample ({self.mir_subsample}) must be >= memory_batch ({self.memory_batch})"
            )
        if not (math.isfinite(self.eru_lambda) and self.eru_lambda >= 0):
            raise ConfigError(f"eru_lambda must be finite and >= 0, got {self.eru_lambda}")
        if not (math.isfinite(self.eru_tau) and self.eru_tau > 0):
            raise ConfigError(f"eru_tau must be finite and > 0, got {self.eru_tau}")
        if self.max_batch < 1:
            raise ConfigError(f"max_batch must be >= 1, got {self.max_batch}")


@dataclass(frozen=True, slots=True)
class OfflineConfig:
    """Configuration of the `Offline` learner (the paper's Off model).

    Attributes:
        lr: SGD learning rate.
        epochs: passes over the fixed dataset.
        batch_size: minibatch size of each pass (reshuffled every epoch).
        channels_last: as in OCLConfig.
        momentum: SGD momentum of the offline fit (the online learners stay plain SGD).
        weight_decay: L2 weight decay of the offline fit.
        optimizer: "sgd" (the paper's) or "adam" (Kingma & Ba; per-parameter step sizes, which
            suit C_n's small, sparse inputs). The offline fit runs once, before the robot drives.
    """

    lr: float = 0.1
    epochs: int = 10
    batch_size: int = 10
    channels_last: bool = True
    momentum: float = 0.0
    weight_decay: float = 0.0
    optimizer: str = "sgd"

    def __post_init__(self) -> None:
        if self.optimizer not in ("sgd", "adam"):
            raise ConfigError(f"optimizer must be 'sgd' or 'adam', got {self.optimizer!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"lr must be a positive finite number, got {self.lr}")
        if self.epochs < 1:
            raise ConfigError(f"epochs must be >= 1, got {self.epochs}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if not 0.0 <= self.momentum < 1.0 or not self.weight_decay >= 0.0:
            raise ConfigError(
                f"need 0 <= momentum < 1 and weight_decay >= 0, got {self.momentum}, "
                f"{self.weight_decay}"
            )
