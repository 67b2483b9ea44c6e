"""Domain-incremental streams: 10 tasks of rising corruption built from any labelled image set.

The training images are shuffled (by the run's seed) and cut into `n_tasks` disjoint parts, the
test images likewise; task t's train and test parts are corrupted at severity level t (level 0
is clean). The stream then feeds each task's training images in batches of `batch_size`, in a
seeded random order.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from arte.core.errors import ConfigError
from arte.experiments.ocl.corruption import CORRUPTIONS, N_LEVELS, corrupt, severity
from arte.experiments.ocl.datasets import Core50NI, LabelledImages, to_float01


@dataclass(frozen=True)
class Task:
    """One task: float32 images `(n, C, H, W)` in [0, 1] and int64 labels, train and test."""

    index: int
    severity: float
    x_train: np.ndarray
    y_train: np.ndarray
    x_test: np.ndarray
    y_test: np.ndarray

    def batches(
        self, batch_size: int, rng: np.random.Generator
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """The training set in shuffled batches of `batch_size` (the last may be smaller)."""
        order = rng.permutation(self.x_train.shape[0])
        for i in range(0, order.shape[0], batch_size):
            idx = order[i : i + batch_size]
            yield self.x_train[idx], self.y_train[idx]


@dataclass(frozen=True)
class DomainIncrementalStream:
    """The tasks of a stream, in order, and what they were built from."""

    name: str
    corruption: str
    tasks: tuple[Task, ...]
    num_classes: int

    @property
    def example_shape(self) -> tuple[int, ...]:
        return tuple(int(s) for s in self.tasks[0].x_train.shape[1:])

    @property
    def n_train(self) -> int:
        return sum(t.x_train.shape[0] for t in self.tasks)


def stream_from_core50(data: Core50NI, max_tasks: int | None = None) -> DomainIncrementalStream:
    """CORe50-NI as a stream: its training batches are the tasks (natural domain shifts, no
    corruption added); every task is scored on the one shared test set."""
    keep = len(data.train) if max_tasks is None else max_tasks
    if not 1 <= keep <= len(data.train):
        raise ConfigError(f"max_tasks must lie in [1, {len(data.train)}], got {max_tasks}")
    x_test = to_float01(data.x_test)
    tasks = tuple(
        Task(i, float(i), to_float01(x), y, x_test, data.y_test)
        for i, (x, y) in enumerate(data.train[:keep])
    )
    return DomainIncrementalStream("core50_ni", "none", tasks, data.num_classes)


def build_stream(
    data: LabelledImages,
    corruption: str,
    seed: int,
    n_tasks: int = N_LEVELS,
    max_tasks: int | None = None,
) -> DomainIncrementalStream:
    """Cut `data` into `n_tasks` tasks of rising `corruption` ('noise', 'blur', 'occlusion').

    Task t gets severity level t (of 10; `n_tasks` must be 10 unless `max_tasks` truncates the
    stream: `max_tasks = 2` keeps the first two tasks of the 10-task split, as the tuning
    protocol uses). Deterministic in `seed`.
    """
    if corruption not in CORRUPTIONS:
        raise ConfigError(f"unknown corruption {corruption!r}; choose one of {CORRUPTIONS}")
    if n_tasks != N_LEVELS:
        raise ConfigError(f"streams have {N_LEVELS} severity levels, got n_tasks={n_tasks}")
    keep = n_tasks if max_tasks is None else max_tasks
    if not 1 <= keep <= n_tasks:
        raise ConfigError(f"max_tasks must lie in [1, {n_tasks}], got {max_tasks}")
    rng = np.random.default_rng([seed, CORRUPTIONS.index(corruption)])
    train_parts = np.array_split(rng.permutation(data.x_train.shape[0]), n_tasks)
    test_parts = np.array_split(rng.permutation(data.x_test.shape[0]), n_tasks)
    tasks = []
    for t in range(keep):
        tr, te = np.sort(train_parts[t]), np.sort(test_parts[t])
        xtr = corrupt(to_float01(data.x_train[tr]), corruption, t, rng)
        xte = corrupt(to_float01(data.x_test[te]), corruption, t, rng)
        tasks.append(Task(t, severity(corruption, t), xtr, data.y_train[tr], xte, data.y_test[te]))
    return DomainIncrementalStream(data.name, corruption, tuple(tasks), data.num_classes)
