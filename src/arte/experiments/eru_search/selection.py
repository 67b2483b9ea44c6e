"""The search's numbers from the stored records: each arm's selection score, the selected
setting, and the confirmation's paired differences with their verdicts.

A *planned run* (`Planned`) is one arm in one cell at one seed, with the benchmark's spec; the
functions here read only `final_accuracy` from the records (a fraction; shown in points, %).

- Selection score of an arm: the mean final accuracy over the cells and the selection seeds,
  with its standard error over the seeds (the mean over the cells per seed, then the sample
  standard deviation of those over √n seeds).
- The selected setting: among the ERU settings whose phase-1 runs all finished, the best
  score; a tie (within 1e-9 points) goes to the smaller λ, then the smaller τ.
- Confirmation: the selected ERU minus ER and minus MIR (and the old default's, when it ran),
  paired by seed and cell (the same stream and initial weights): per cell and pooled, mean ±
  standard error over the pairs, and the pairs each side won; the verdict says "beats" only
  when the pooled mean exceeds twice its standard error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from arte.experiments.eru_search.benchmarks import Benchmark
from arte.experiments.eru_search.plan import OLD_DEFAULT, Arm, Cell, SearchPlan
from arte.metrics.stats import standard_error
from arte.sweep import Result, Spec
from arte.sweep.records import Record, codec

TIE_POINTS = 1e-9
"""Scores closer than this (points) are a tie."""


@dataclass(frozen=True, slots=True)
class Planned:
    """One run of the search: `arm` in `cell` at `seed`, and the benchmark's spec of it."""

    arm: Arm
    cell: Cell
    seed: int
    spec: Spec

    def key(self) -> str:
        """The spec's key (the run's file name)."""
        return str(self.spec.key())


def accuracy(
    runs: Sequence[Planned], results: Mapping[str, Result]
) -> dict[tuple[str, int, str], float]:
    """{(cell label, seed, arm name): final accuracy in points} of the finished runs."""
    return {
        (p.cell.label, p.seed, p.arm.name): 100.0 * float(results[p.key()]["final_accuracy"])
        for p in runs
        if p.key() in results
    }


@dataclass(frozen=True, slots=True)
class Score(Record):
    """An arm's selection score (points), and its JSON entry of the report (the arm's fields
    first, then these).

    Attributes:
        arm: the arm.
        mean: mean final accuracy over its finished (cell, seed) runs (NaN: none).
        se: standard error over the seeds of the per-seed means over the cells (NaN: < 2 seeds).
        per_seed: the mean over the cells per seed (only seeds with every cell finished).
        per_cell: the mean over the seeds per cell label.
        finished, planned: its runs finished and planned.
    """

    arm: Arm = field(metadata=codec(inline=True))
    mean: float
    se: float
    per_seed: dict[int, float]
    per_cell: dict[str, float]
    finished: int
    planned: int

    @property
    def complete(self) -> bool:
        """Every planned run finished."""
        return self.finished == self.planned


def scores(runs: Sequence[Planned], results: Mapping[str, Result]) -> list[Score]:
    """The selection score of every arm of `runs`, in their order of first appearance."""
    acc = accuracy(runs, results)
    out = []
    for arm in dict.fromkeys(p.arm for p in runs):
        mine = [p for p in runs if p.arm == arm]
        cells = list(dict.fromkeys(p.cell.label for p in mine))
        seeds = list(dict.fromkeys(p.seed for p in mine))
        values = [acc[(p.cell.label, p.seed, arm.name)] for p in mine if p.key() in results]
        per_seed = {
            s: float(np.mean([acc[(c, s, arm.name)] for c in cells]))
            for s in seeds
            if all((c, s, arm.name) in acc for c in cells)
        }
        per_cell = {
            c: float(np.mean(v))
            for c in cells
            if (v := [acc[(c, s, arm.name)] for s in seeds if (c, s, arm.name) in acc])
        }
        mean = float(np.mean(values)) if values else math.nan
        out.append(
            Score(arm, mean, standard_error(list(per_seed.values())), per_seed, per_cell,
                  len(values), len(mine))
        )  # fmt: skip
    return out


def select(grid: Sequence[Score]) -> Score | None:
    """The best complete ERU score (ties: the smaller λ, then τ); None if none is complete."""
    done = [s for s in grid if s.arm.method == "eru" and s.complete and math.isfinite(s.mean)]
    if not done:
        return None
    top = max(s.mean for s in done)
    tied = [s for s in done if s.mean >= top - TIE_POINTS]
    return min(tied, key=lambda s: (s.arm.lam, s.arm.tau))


@dataclass(frozen=True, slots=True)
class Paired(Record):
    """`new` − `other` over the (cell, seed) pairs both finished (points), and its JSON entry
    of the report (these, then the pooled mean, its standard errors and the counts).

    Attributes:
        new, other: the arms' names.
        per_cell: {cell label: the differences in seed order}.
        per_seed: the mean difference over the cells per seed (seeds with every cell paired).
    """

    new: str
    other: str
    per_cell: dict[str, list[float]]
    per_seed: dict[int, float]

    JSON_DERIVED: ClassVar[Mapping[str, str]] = {
        "mean": "mean", "se": "se", "se_over_seeds": "se_seeds", "n": "n", "higher": "higher",
        "lower": "lower", "equal": "equal",
    }  # fmt: skip

    @property
    def diffs(self) -> list[float]:
        """Every pair's difference, cell by cell."""
        return [d for ds in self.per_cell.values() for d in ds]

    @property
    def mean(self) -> float:
        return float(np.mean(self.diffs)) if self.diffs else math.nan

    @property
    def se(self) -> float:
        """Standard error of the mean over the pairs (NaN: < 2)."""
        return standard_error(self.diffs)

    @property
    def se_seeds(self) -> float:
        """Standard error over the seeds of the per-seed mean differences (pairs of one seed
        share the initial weights; NaN: < 2 seeds)."""
        return standard_error(list(self.per_seed.values()))

    def counts(self) -> tuple[int, int, int]:
        """Pairs where `new` is higher, lower, equal."""
        arr = np.asarray(self.diffs)
        return int((arr > 0).sum()), int((arr < 0).sum()), int((arr == 0).sum())

    @property
    def n(self) -> int:
        """The pairs."""
        return len(self.diffs)

    @property
    def higher(self) -> int:
        """Pairs where `new` is higher."""
        return self.counts()[0]

    @property
    def lower(self) -> int:
        """Pairs where `new` is lower."""
        return self.counts()[1]

    @property
    def equal(self) -> int:
        """Pairs where both are equal."""
        return self.counts()[2]


def paired(runs: Sequence[Planned], results: Mapping[str, Result], new: Arm, other: Arm) -> Paired:
    """`new` − `other` paired by (cell, seed) over the finished runs of `runs`."""
    acc = accuracy(runs, results)
    cells = list(dict.fromkeys(p.cell.label for p in runs))
    seeds = list(dict.fromkeys(p.seed for p in runs))

    def diff(c: str, s: int) -> float | None:
        a, b = acc.get((c, s, new.name)), acc.get((c, s, other.name))
        return None if a is None or b is None else a - b

    per_cell = {c: [d for s in seeds if (d := diff(c, s)) is not None] for c in cells}
    per_seed = {}
    for s in seeds:
        ds = [diff(c, s) for c in cells]
        if all(d is not None for d in ds):
            per_seed[s] = float(np.mean([d for d in ds if d is not None]))
    return Paired(new.name, other.name, per_cell, per_seed)


def verdict(p: Paired, seeds_text: str) -> str:
    """The plain sentence on `p`: 'ERU at λ=…, τ=… beats / does not beat ER on the
    confirmation seeds by … ± …' ("beats": the pooled mean above twice its standard error)."""
    who = p.new.replace("ERU λ=", "ERU at λ=").replace(" τ=", ", τ=")
    n = len(p.diffs)
    if n == 0:
        return f"{who} against {p.other}: no paired runs yet."
    size = f"{p.mean:+.2f} ± {p.se:.2f} points" if n > 1 else f"{p.mean:+.2f} points (one pair)"
    where = f"on the confirmation seeds ({seeds_text}; mean ± standard error over {n} pairs)"
    if n > 1 and p.mean - 2 * p.se > 0:
        return f"{who} beats {p.other} {where} by {size}."
    if n > 1 and p.mean + 2 * p.se < 0:
        return (
            f"{who} does not beat {p.other} {where}: the difference is {size}, more than two "
            "standard errors below zero."
        )
    return (
        f"{who} does not beat {p.other} {where}: the difference is {size}, within two "
        "standard errors of zero."
    )


def phase1_runs(plan: SearchPlan, bench: Benchmark) -> list[Planned]:
    """Phase 1: ER, MIR and ERU at every setting, every selection cell and seed (seed-major:
    every arm and cell gets the first seed before any gets the second)."""
    return [
        Planned(arm, cell, seed, bench.spec(arm, cell, seed))
        for seed in plan.selection_seeds
        for cell in bench.selection_cells()
        for arm in plan.selection_arms()
    ]


def phase2_runs(plan: SearchPlan, bench: Benchmark, selected: tuple[float, float]) -> list[Planned]:
    """Phase 2: ER, MIR, the selected ERU (and the old default's) on every confirmation cell
    and seed (seed-major)."""
    return [
        Planned(arm, cell, seed, bench.spec(arm, cell, seed))
        for seed in plan.confirm_seeds
        for cell in bench.confirm_cells()
        for arm in plan.confirm_arms(selected)
    ]


@dataclass(frozen=True, slots=True)
class SearchState:
    """Where the search stands, from the stored records.

    Attributes:
        phase1: the phase-1 runs; phase2: the phase-2 runs (empty until phase 1 is complete).
        results: the stored records of both phases by key.
        grid: every phase-1 arm's score (ER, MIR, then the grid in λ-major order).
        selected: the selected ERU score (provisional while phase 1 is incomplete; None when no
            setting has all its runs).
        comparisons: phase 2's paired differences: the selected ERU − ER, − MIR; then, when it
            ran, the old default − ER, − MIR and the selected − the old default.
    """

    phase1: list[Planned]
    phase2: list[Planned]
    results: dict[str, Result]
    grid: list[Score]
    selected: Score | None
    comparisons: list[Paired]

    @property
    def phase1_complete(self) -> bool:
        return all(p.key() in self.results for p in self.phase1)

    @property
    def phase2_complete(self) -> bool:
        return bool(self.phase2) and all(p.key() in self.results for p in self.phase2)

    @property
    def keys(self) -> tuple[str, ...]:
        """The keys of every run planned so far (phase 1, then phase 2)."""
        return tuple(p.key() for p in (*self.phase1, *self.phase2))

    @classmethod
    def build(
        cls,
        plan: SearchPlan,
        bench: Benchmark,
        finished: Callable[[Sequence[Spec]], Mapping[str, Result]],
    ) -> SearchState:
        """The state of `plan` on `bench`; `finished(specs)` gives the stored records of specs
        by key (the store's `finished`)."""
        p1 = phase1_runs(plan, bench)
        results = dict(finished([p.spec for p in p1]))
        grid = scores(p1, results)
        sel = select(grid)
        done1 = all(p.key() in results for p in p1)
        p2: list[Planned] = []
        comps: list[Paired] = []
        if done1 and sel is not None and sel.arm.setting is not None:
            p2 = phase2_runs(plan, bench, sel.arm.setting)
            results.update(finished([p.spec for p in p2]))
            arms = plan.confirm_arms(sel.arm.setting)
            er, mir, new = arms[0], arms[1], arms[2]
            comps = [paired(p2, results, new, er), paired(p2, results, new, mir)]
            if len(arms) > 3:
                old = Arm("eru", *OLD_DEFAULT)
                comps += [paired(p2, results, old, er), paired(p2, results, old, mir)]
                comps.append(paired(p2, results, new, old))
        return cls(p1, p2, results, grid, sel, comps)


__all__ = [
    "Paired",
    "Planned",
    "Score",
    "SearchState",
    "accuracy",
    "paired",
    "phase1_runs",
    "phase2_runs",
    "scores",
    "select",
    "verdict",
]
