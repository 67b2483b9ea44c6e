"""Configuration of the learners: frozen dataclasses with documented defaults, and the named
online learning rates.

Defaults follow Mai et al. (2022), "Online Continual Learning in Image Classification: An
Empirical Survey": plain SGD, learning rate `SURVEY_LR`, incoming batch 10, memory batch 10, MIR
scoring a random subsample of 50 memory examples. λ = 1e-4 and τ = 2 of ERU were chosen on the
first two tasks of MNIST-5k (docs/learning.md); the paper gives no values. The image benchmark
runs with the rate tuned there (`IMAGE_BENCHMARK_LR`), the ARTE loop with its own held-out
choice (`ONLINE_LR`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from arte.core.errors import ConfigError
from arte.core.limits import check_int, check_number

SURVEY_LR = 0.1
"""Mai et al.'s SGD learning rate, tuned there for image models learned from scratch: the
default of `OCLConfig` (a learner built without a rate) and of the terrain study, which keeps
the rate its runs were made with."""

ONLINE_LR = 3e-4
"""The ARTE loop's online rate (`ArteConfig.ocl`: Adam, as the Off model is trained), chosen
held out by seed on env1-3's tours (design seeds 0-4) for learners that start from the Off
model and replay their memory between arrivals (docs/arte.md, "MIR between arrivals"). After
500 samples Adam at 1e-3 adapts a little better (ERU's held-out online Spearman 0.32 / 0.38 /
0.50 in env1-3 against 0.27 / 0.36 / 0.47, `arte experiment adaptation`), but over a longer
stream it drifts: after 3000 samples (three tours, twice) 0.38 / 0.31 in env1 / env2 against
0.44 / 0.41 at 3e-4, its ‖θ‖² growing 2.4 times as fast (`scripts/long_stream.py`, 4 held-out
seeds). A robot learns for hours, so 3e-4 it is. Plain SGD at 0.03, the rate before Adam, moved
the model too little in the samples it gets; at `SURVEY_LR` plain SGD flattened the predictions
(`scripts/online_lr.py`)."""

IMAGE_BENCHMARK_LR = 0.03
"""The SGD rate of the image benchmark (`arte bench ocl`, Table III), tuned for ER, MIR and ERU
on the first two tasks of MNIST-5k (docs/learning.md). A choice of its own, apart from
`ONLINE_LR`: either may change without the other."""

ERU_LAMBDA = 1e-4
"""ERU's λ, the one default of every ERU learner (`OCLConfig`, the ARTE loop, the terrain
study): chosen on the loop's learner by `arte experiment adaptation --eru-lambda ...` on seeds
0-1 of env1-3 (docs/learning.md, "Searching λ and τ")."""

ERU_TAU = 2.0
"""ERU's τ of `OCLConfig` and the terrain study (the paper's setting)."""

LOOP_ERU_TAU = 8.0
"""ERU's τ in the ARTE loop (`ArteConfig.ocl`): the search's pick on the loop's learner."""

IMAGE_BENCHMARK_ERU_LAMBDA = 1e-3
"""ERU's λ of the image benchmark (`arte bench ocl`, Table III), tuned with `IMAGE_BENCHMARK_LR`
on the first two tasks of MNIST-5k (docs/learning.md)."""

IMAGE_BENCHMARK_ERU_TAU = 2.0
"""ERU's τ of the image benchmark, tuned with its λ."""

MAX_MEMORY_CAPACITY = 10_000_000
"""Most examples a replay memory may hold (its bytes are checked where the example shape is
known: `ReservoirMemory`, `ArteConfig`)."""


@dataclass(frozen=True, slots=True)
class OCLConfig:
    """Configuration shared by the online learners (FineTune, ER, MIR, ERU).

    Attributes:
        lr: SGD learning rate (no momentum, no weight decay), also the step size of MIR's
            virtual update. Default `SURVEY_LR` (Mai et al.'s); the loop runs `ONLINE_LR`, the
            image benchmark `IMAGE_BENCHMARK_LR`.
        memory_capacity: reservoir memory size in examples (unused by FineTune).
        memory_batch: examples retrieved from memory per step (Mai et al.: 10); MIR's top k.
        mir_subsample: random memory examples MIR scores per step (Mai et al.: 50).
        eru_lambda: λ of the ERU loss L = CE + λ·exp(σ/τ)·‖θ‖². λ = 0 makes ERU equal MIR.
        eru_tau: τ of the ERU loss (temperature of the entropy, in nats).
        max_batch: largest incoming batch `observe` accepts (guards against passing a dataset).
        iterations: optimiser steps per incoming batch, each on the batch and a fresh memory
            batch (Mai et al.'s repeated iterations; the memory takes the batch once, after
            the last step). 1: the paper's one step.
        label_sigma: 0: the loss is cross-entropy against the class (the paper's, and the image
            benchmarks'). > 0, for ordered classes such as C_r's bins: cross-entropy against a
            discrete Gaussian of this many classes' standard deviation around the true class
            (`losses.class_loss`), used by the step and by MIR's interference scores alike.
        optimizer: "sgd" (plain SGD at `lr`: Mai et al.'s, and the image benchmark's) or
            "adam" (Kingma & Ba at `lr`, per-parameter step sizes; the ARTE loop's, chosen held
            out by seed: docs/arte.md, "Adaptation"). MIR's virtual step is an SGD step of
            `lr` either way: its ranking of the memory is, to first order, the gradients'
            alignment, whatever the step's size.
        mirror: every step mirrors each of its examples (the new batch's and the memory
            batch's) left to right with probability 1/2, drawn from the learner's generator
            (the memory keeps them as they came). For examples whose class does not change
            under the mirror: ARTE's C_n patches, whose columns run left to right across the
            robot (a left-right symmetric robot feels a mirrored patch as it feels the patch:
            C_r's roll rate only changes sign). Off by default (a mirrored digit is not the
            digit); the ARTE loop's default (docs/arte.md, "The mirror").
        channels_last: keep the model and image batches `(B, C, H, W)` in torch's channels-last
            memory format. Off by default: oneDNN's CPU convolutions crash (abort or segfault
            in `backward`) on channels-last tensors whose spatial size reaches 1 × 1, which the
            reduced ResNet does on small images, and the crash depends on the CPU. Opt in only
            for inputs that stay larger than 1 × 1 through the network (BENCHMARKS.md has the
            speed it buys). Applies only to examples of 3 dimensions.

    Limits (docs/settings.md): lr in (0, 100]; memory_capacity in [0, 10**7] (0: no memory,
    which only FineTune accepts; the learners that replay refuse it); memory_batch in
    [1, 10**5]; mir_subsample in [memory_batch, 10**6]; max_batch in [1, 10**6]; eru_lambda
    in [0, 10**6]; eru_tau in (0, 10**6]; iterations in [1, 1000]; label_sigma in [0, 1000].
    """

    lr: float = SURVEY_LR
    memory_capacity: int = 1000
    memory_batch: int = 10
    mir_subsample: int = 50
    eru_lambda: float = ERU_LAMBDA
    eru_tau: float = ERU_TAU
    max_batch: int = 4096
    channels_last: bool = False
    iterations: int = 1
    label_sigma: float = 0.0
    optimizer: str = "sgd"
    mirror: bool = False

    def __post_init__(self) -> None:
        if self.optimizer not in ("sgd", "adam"):
            raise ConfigError(f"optimizer must be 'sgd' or 'adam', got {self.optimizer!r}")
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
        if not isinstance(self.mirror, bool):
            raise ConfigError(f"mirror must be true or false, got {self.mirror!r}")
        owner = "OCLConfig"
        check_number(owner, "lr", self.lr, lo=0, lo_open=True, hi=100.0)
        check_int(owner, "memory_capacity", self.memory_capacity, 0, MAX_MEMORY_CAPACITY)
        check_int(owner, "memory_batch", self.memory_batch, 1, 10**5)
        check_int(owner, "mir_subsample", self.mir_subsample, 1, 10**6)
        check_int(owner, "max_batch", self.max_batch, 1, 10**6)
        check_int(owner, "iterations", self.iterations, 1, 1000)
        check_number(owner, "label_sigma", self.label_sigma, lo=0, hi=1000.0)
        check_number(owner, "eru_lambda", self.eru_lambda, lo=0, hi=1e6)
        check_number(owner, "eru_tau", self.eru_tau, lo=0, lo_open=True, hi=1e6)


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
        label_sigma: as in OCLConfig (0: plain cross-entropy).
        mirror: as in OCLConfig: each minibatch's examples mirrored left to right at random.

    Limits (docs/settings.md): lr in (0, 100]; epochs in [1, 10**5]; batch_size in
    [1, 10**6]; momentum in [0, 1); weight_decay finite in [0, 10**3]; label_sigma in
    [0, 1000].
    """

    lr: float = 0.1
    epochs: int = 10
    batch_size: int = 10
    channels_last: bool = False
    momentum: float = 0.0
    weight_decay: float = 0.0
    optimizer: str = "sgd"
    label_sigma: float = 0.0
    mirror: bool = False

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
        if not isinstance(self.mirror, bool):
            raise ConfigError(f"mirror must be true or false, got {self.mirror!r}")
        owner = "OfflineConfig"
        check_number(owner, "lr", self.lr, lo=0, lo_open=True, hi=100.0)
        check_int(owner, "epochs", self.epochs, 1, 10**5)
        check_int(owner, "batch_size", self.batch_size, 1, 10**6)
        check_number(owner, "momentum", self.momentum, lo=0, hi=1.0)
        check_number(owner, "weight_decay", self.weight_decay, lo=0, hi=1e3)
        check_number(owner, "label_sigma", self.label_sigma, lo=0, hi=1000.0)
