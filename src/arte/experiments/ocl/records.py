"""Table III's run record, typed: what `run_one` returns and the store keeps.

Its JSON is the records' codec's (`arte.sweep.records`): `OclRun.to_json()` is the dict the run
function has always returned (the store's `version`, `key` and `spec` envelope first, then the
scores, same order), and `OclRun.from_json` reads a stored record back (the NaN literals of the
older records as NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

from arte.sweep.records import JsonObject, Record


@dataclass(frozen=True, slots=True)
class OclRun(Record):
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
    spec: JsonObject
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


__all__ = ["OclRun"]
