"""The terrain study's run records, typed: what `run_one` returns and the store keeps.

Their JSON is the records' codec's (`arte.sweep.records`): `TerrainRun.to_json()` is the dict
the run function has always returned (same keys, same order), and `TerrainRun.from_json` reads
it back, from a stored record too (whose `version`, `key` and `spec` envelope it leaves to the
store; the NaN literals of the older records read as NaN). A run's scores are
`ReferenceScores` (joint, gbdt: accuracy per task) or `OnlineScores` (an online learner: the
matrices after every task), written into the run's object (`inline`) and read back as the one
whose fields the record holds (an online run's `accuracy_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arte.sweep.records import Record, codec

Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True, slots=True)
class ReferenceScores(Record):
    """A reference's scores per task (fractions; Spearman of the expected class with C_r) and
    their means over the tasks (the Spearman's over the finite ones)."""

    task_accuracy: tuple[float, ...]
    task_within1: tuple[float, ...]
    task_spearman: tuple[float, ...]
    final_accuracy: float
    final_within1: float
    final_spearman: float


@dataclass(frozen=True, slots=True)
class OnlineScores(Record):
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


@dataclass(frozen=True, slots=True)
class TerrainRun(Record):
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
    scores: OnlineScores | ReferenceScores = field(metadata=codec(inline=True))
    wall_s: float
    threads: int
    host: str
    torch: str

    @property
    def online(self) -> bool:
        """Whether an online learner made the run (not a reference)."""
        return isinstance(self.scores, OnlineScores)


__all__ = ["OnlineScores", "ReferenceScores", "TerrainRun"]
