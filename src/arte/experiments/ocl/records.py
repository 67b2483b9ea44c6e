"""Table III's run record, typed: what `run_one` returns and the store keeps.

`OclRun.to_json()` is exactly the dict the run function has always returned (the store's
`version`, `key` and `spec` envelope first, then the scores, same order: the bytes on disk are
unchanged), and `OclRun.from_json` reads a stored record back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from arte.core.errors import InputError


@dataclass(frozen=True, slots=True)
class OclRun:
    """One stream's record.

    Attributes:
        version, key, spec: the store's envelope (result version, run key, the spec's identity).
        final_accuracy: mean of the last row of `accuracy_matrix`.
        accuracy_matrix: (T, T), row i: after task i, column j: task j's test set.
        forgetting: `forgetting(accuracy_matrix)`.
        samples_per_s, train_s, wall_s: training speed and times (s).
        steps: learner steps; mean_loss_last_task, mean_penalty, mean_entropy: their means.
        device, threads, host, torch: where and with what it ran.
    """

    version: int
    key: str
    spec: dict[str, Any]
    final_accuracy: float
    accuracy_matrix: tuple[tuple[float, ...], ...]
    forgetting: float
    samples_per_s: float
    train_s: float
    wall_s: float
    steps: int
    mean_loss_last_task: float
    mean_penalty: float
    mean_entropy: float
    device: str
    threads: int
    host: str
    torch: str

    def to_json(self) -> dict[str, Any]:
        """The record's fields, in their order."""
        return {
            "version": self.version,
            "key": self.key,
            "spec": dict(self.spec),
            "final_accuracy": self.final_accuracy,
            "accuracy_matrix": [list(r) for r in self.accuracy_matrix],
            "forgetting": self.forgetting,
            "samples_per_s": self.samples_per_s,
            "train_s": self.train_s,
            "wall_s": self.wall_s,
            "steps": self.steps,
            "mean_loss_last_task": self.mean_loss_last_task,
            "mean_penalty": self.mean_penalty,
            "mean_entropy": self.mean_entropy,
            "device": self.device,
            "threads": self.threads,
            "host": self.host,
            "torch": self.torch,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> OclRun:
        """What `to_json` wrote; InputError naming the missing field of another record."""
        try:
            return cls(
                int(d["version"]),
                str(d["key"]),
                dict(d["spec"]),
                float(d["final_accuracy"]),
                tuple(tuple(float(v) for v in row) for row in d["accuracy_matrix"]),
                float(d["forgetting"]),
                float(d["samples_per_s"]),
                float(d["train_s"]),
                float(d["wall_s"]),
                int(d["steps"]),
                float(d["mean_loss_last_task"]),
                float(d["mean_penalty"]),
                float(d["mean_entropy"]),
                str(d["device"]),
                int(d["threads"]),
                str(d["host"]),
                str(d["torch"]),
            )
        except KeyError as exc:
            raise InputError(f"not a Table III run record: no field {exc}") from None


__all__ = ["OclRun"]
