"""The terrain study's run records, typed: what `run_one` returns and the store keeps.

`TerrainRun.to_json()` is exactly the dict the run function has always returned (same keys, same
order, so the bytes on disk are unchanged), and `TerrainRun.from_json` reads it back, from a
stored record too (whose `version`, `key` and `spec` envelope it leaves to the store). A run's
scores are `ReferenceScores` (joint, gbdt: accuracy per task) or `OnlineScores` (an online
learner: the matrices after every task).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from arte.core.errors import InputError

Matrix = tuple[tuple[float, ...], ...]


def _matrix(rows: Sequence[Sequence[float]]) -> Matrix:
    return tuple(tuple(float(v) for v in row) for row in rows)


def _floats(values: Sequence[Any]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _ints(values: Sequence[Any]) -> tuple[int, ...]:
    return tuple(int(v) for v in values)


@dataclass(frozen=True, slots=True)
class ReferenceScores:
    """A reference's scores per task (fractions; Spearman of the expected class with C_r) and
    their means over the tasks (the Spearman's over the finite ones)."""

    task_accuracy: tuple[float, ...]
    task_within1: tuple[float, ...]
    task_spearman: tuple[float, ...]
    final_accuracy: float
    final_within1: float
    final_spearman: float

    def to_json(self) -> dict[str, Any]:
        """The record's fields, in their order."""
        return {
            "task_accuracy": list(self.task_accuracy),
            "task_within1": list(self.task_within1),
            "task_spearman": list(self.task_spearman),
            "final_accuracy": self.final_accuracy,
            "final_within1": self.final_within1,
            "final_spearman": self.final_spearman,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ReferenceScores:
        """What `to_json` wrote."""
        return cls(
            _floats(d["task_accuracy"]),
            _floats(d["task_within1"]),
            _floats(d["task_spearman"]),
            float(d["final_accuracy"]),
            float(d["final_within1"]),
            float(d["final_spearman"]),
        )


@dataclass(frozen=True, slots=True)
class OnlineScores:
    """An online learner's run: the (T, T) accuracy, within-one-class and Spearman matrices
    (row i: after task i; rows before the first online task: the starting model), their last
    rows' means, the forgetting, and the learner's steps, speed and mean losses."""

    accuracy_matrix: Matrix
    within1_matrix: Matrix
    final_accuracy: float
    final_within1: float
    spearman_matrix: Matrix
    final_spearman: float
    forgetting: float
    task_accuracy: tuple[float, ...]
    task_spearman: tuple[float, ...]
    steps: int
    samples_per_s: float
    train_s: float
    mean_loss_per_task: tuple[float, ...]
    mean_ce: float
    mean_penalty: float
    mean_entropy: float
    online_tasks: tuple[int, ...]

    def to_json(self) -> dict[str, Any]:
        """The record's fields, in their order."""
        return {
            "accuracy_matrix": [list(r) for r in self.accuracy_matrix],
            "within1_matrix": [list(r) for r in self.within1_matrix],
            "final_accuracy": self.final_accuracy,
            "final_within1": self.final_within1,
            "spearman_matrix": [list(r) for r in self.spearman_matrix],
            "final_spearman": self.final_spearman,
            "forgetting": self.forgetting,
            "task_accuracy": list(self.task_accuracy),
            "task_spearman": list(self.task_spearman),
            "steps": self.steps,
            "samples_per_s": self.samples_per_s,
            "train_s": self.train_s,
            "mean_loss_per_task": list(self.mean_loss_per_task),
            "mean_ce": self.mean_ce,
            "mean_penalty": self.mean_penalty,
            "mean_entropy": self.mean_entropy,
            "online_tasks": list(self.online_tasks),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> OnlineScores:
        """What `to_json` wrote."""
        return cls(
            _matrix(d["accuracy_matrix"]),
            _matrix(d["within1_matrix"]),
            float(d["final_accuracy"]),
            float(d["final_within1"]),
            _matrix(d["spearman_matrix"]),
            float(d["final_spearman"]),
            float(d["forgetting"]),
            _floats(d["task_accuracy"]),
            _floats(d["task_spearman"]),
            int(d["steps"]),
            float(d["samples_per_s"]),
            float(d["train_s"]),
            _floats(d["mean_loss_per_task"]),
            float(d["mean_ce"]),
            float(d["mean_penalty"]),
            float(d["mean_entropy"]),
            _ints(d["online_tasks"]),
        )


@dataclass(frozen=True, slots=True)
class TerrainRun:
    """One run's record: its data (task names, cache seed, held-out block, sizes, the C_r bin
    edges, the majority class's accuracy per task), its scores, and where and how long it ran."""

    tasks: tuple[str, ...]
    data_seed: int
    test_block: int
    n_train: tuple[int, ...]
    n_test: tuple[int, ...]
    guarded: tuple[int, ...]
    bins: tuple[float, ...]
    majority_accuracy: tuple[float, ...]
    scores: ReferenceScores | OnlineScores
    wall_s: float
    threads: int
    host: str
    torch: str

    @property
    def online(self) -> bool:
        """Whether an online learner made the run (not a reference)."""
        return isinstance(self.scores, OnlineScores)

    def to_json(self) -> dict[str, Any]:
        """The run function's result: the data, the scores, then wall_s, threads, host, torch."""
        return {
            "tasks": list(self.tasks),
            "data_seed": self.data_seed,
            "test_block": self.test_block,
            "n_train": list(self.n_train),
            "n_test": list(self.n_test),
            "guarded": list(self.guarded),
            "bins": list(self.bins),
            "majority_accuracy": list(self.majority_accuracy),
            **self.scores.to_json(),
            "wall_s": self.wall_s,
            "threads": self.threads,
            "host": self.host,
            "torch": self.torch,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> TerrainRun:
        """A record as `to_json` (or the store, with its envelope) wrote it; InputError naming
        the missing field of one that is not a terrain run."""
        try:
            online = "accuracy_matrix" in d
            scores = OnlineScores.from_json(d) if online else ReferenceScores.from_json(d)
            return cls(
                tuple(str(t) for t in d["tasks"]),
                int(d["data_seed"]),
                int(d["test_block"]),
                _ints(d["n_train"]),
                _ints(d["n_test"]),
                _ints(d["guarded"]),
                _floats(d["bins"]),
                _floats(d["majority_accuracy"]),
                scores,
                float(d["wall_s"]),
                int(d["threads"]),
                str(d["host"]),
                str(d["torch"]),
            )
        except KeyError as exc:
            raise InputError(f"not a terrain run record: no field {exc}") from None


__all__ = ["OnlineScores", "ReferenceScores", "TerrainRun"]
