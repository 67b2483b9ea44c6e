"""Table III's runs: `RunSpec`, the sweep engine's spec of one (dataset, corruption, memory,
method, seed) stream, and `sweep_specs`, a sweep of them in seed-major order."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from arte.core.errors import ConfigError
from arte.core.limits import check_int, check_number, check_seed, check_threads
from arte.learning.config import (
    IMAGE_BENCHMARK_ERU_LAMBDA,
    IMAGE_BENCHMARK_ERU_TAU,
    IMAGE_BENCHMARK_LR,
    MAX_MEMORY_CAPACITY,
)
from arte.learning.learners import ONLINE_LEARNERS
from arte.sweep.records import JsonObject

RESULT_VERSION = 1
DATASETS = ("mnist5k", "mini_imagenet", "core50_ni")
METHODS = tuple(ONLINE_LEARNERS)  # ft, er, mir, eru


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One benchmark run. Hyperparameters default to docs/learning.md's tuned values.

    Attributes:
        dataset: 'mnist5k', 'mini_imagenet' or 'core50_ni' (the last two read `data_root`).
        corruption: 'noise', 'blur' or 'occlusion' ('none' for core50_ni, whose domains are
            natural).
        memory: reservoir capacity in examples.
        method: 'ft', 'er', 'mir' or 'eru'.
        seed: seed of the task split, the stream order, the corruption and the model init.
        lr: SGD learning rate.
        eru_lambda, eru_tau: ERU's λ and τ (ignored by the other methods). λ = 1e-3, τ = 2:
            the pick of `arte experiment eru-search` on Table III (one selection seed, the
            noise cell at memory 1000; results/eru_search_table3_noise): it did not beat ER or
            MIR on seeds 10-12 (docs/learning.md, "Searching λ and τ").
        max_tasks: train/evaluate only the first tasks (None: all 10); the tuning protocol uses 2.
        nf: width of Reduced ResNet18 (20 as in Mai et al.; smaller only for quick checks).
        train_per_task, test_per_task: keep only the first n images of each task (None: all;
            for quick checks).
        batch_size: incoming batch (10); memory batch and MIR subsample are OCLConfig's (10, 50).
        device: torch device ('cpu' or 'cuda').
        threads: torch intra-op threads of the run.
        data_root: folder of dataset files (mini_imagenet only).
        channels_last: run the model in torch's channels-last memory format (opt-in: faster
            convolutions on some CPUs, BENCHMARKS.md; the learner keeps the contiguous format,
            with a warning, where a convolution would reach 1 × 1, which crashed oneDNN). Same
            results up to float rounding: part of the key (`-cl`) only when set.
    """

    dataset: str
    corruption: str
    memory: int
    method: str
    seed: int
    lr: float = IMAGE_BENCHMARK_LR
    eru_lambda: float = IMAGE_BENCHMARK_ERU_LAMBDA
    eru_tau: float = IMAGE_BENCHMARK_ERU_TAU
    max_tasks: int | None = None
    nf: int = 20
    train_per_task: int | None = None
    test_per_task: int | None = None
    batch_size: int = 10
    device: str = "cpu"
    threads: int = 1
    data_root: str | None = None
    channels_last: bool = False

    def __post_init__(self) -> None:
        o = "RunSpec"
        check_int(o, "memory", self.memory, 0, MAX_MEMORY_CAPACITY)
        check_seed(o, "seed", self.seed)
        check_number(o, "lr", self.lr, lo=0, lo_open=True, hi=100.0)
        check_number(o, "eru_lambda", self.eru_lambda, lo=0, hi=1e6)
        check_number(o, "eru_tau", self.eru_tau, lo=0, lo_open=True, hi=1e6)
        if self.max_tasks is not None:
            check_int(o, "max_tasks", self.max_tasks, 1, 10_000)
        check_int(o, "nf", self.nf, 1, 4096)
        for name in ("train_per_task", "test_per_task"):
            if getattr(self, name) is not None:
                check_int(o, name, getattr(self, name), 1, 10_000_000)
        check_int(o, "batch_size", self.batch_size, 1, 100_000)
        check_threads(o, "threads", self.threads)

    def identity(self) -> JsonObject:
        """The fields that decide the result (device, threads and data_root do not)."""
        d = dataclasses.asdict(self)
        for k in ("device", "threads", "data_root"):
            d.pop(k)
        if self.method != "eru":
            d.pop("eru_lambda")
            d.pop("eru_tau")
        for k in ("nf", "train_per_task", "test_per_task", "channels_last"):  # when changed
            if d[k] == RunSpec.__dataclass_fields__[k].default:
                d.pop(k)
        return d

    def key(self) -> str:
        """File name stem of this run's result."""
        parts = [self.dataset, self.corruption, f"m{self.memory}", self.method, f"s{self.seed}"]
        parts.append(f"lr{self.lr:g}")
        if self.method == "eru":
            parts += [f"lam{self.eru_lambda:g}", f"tau{self.eru_tau:g}"]
        if self.max_tasks is not None:
            parts.append(f"T{self.max_tasks}")
        if self.nf != 20:
            parts.append(f"nf{self.nf}")
        if self.train_per_task is not None or self.test_per_task is not None:
            parts.append(f"n{self.train_per_task}x{self.test_per_task}")
        if self.channels_last:
            parts.append("cl")
        return "-".join(parts)


def sweep_specs(
    dataset: str,
    corruptions: Sequence[str],
    memories: Sequence[int],
    methods: Sequence[str],
    seeds: int | Sequence[int],
    **fields: Any,
) -> list[RunSpec]:
    """All runs of a sweep in seed-major order (then corruption, memory, method)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    for m in methods:
        if m not in METHODS:
            raise ConfigError(f"unknown method {m!r}; choose from {METHODS}")
    return [
        RunSpec(dataset, c, mem, m, s, **fields)
        for s in seed_list
        for c in corruptions
        for mem in memories
        for m in methods
    ]


__all__ = ["DATASETS", "METHODS", "RESULT_VERSION", "RunSpec", "sweep_specs"]
