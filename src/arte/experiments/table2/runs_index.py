"""What Table II's report reads: the metrics of a run (`Metric`, the rows of each table) and
the stored runs indexed by env, method and trial (`RunIndex`)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from arte.experiments.table2.records import Table2Run, stored_runs
from arte.experiments.table2.spec import (
    PMI_LABELS,
    PMI_METRICS,
    STUDY_METHODS,
    Table2Spec,
)
from arte.metrics.pmi import COMPONENTS
from arte.metrics.stats import Values
from arte.sweep import Standing
from arte.sweep.records import JsonValue


@dataclass(frozen=True, slots=True)
class Metric:
    """One per-run number of the report: its row label, how to read it off a run (NaN where
    the run has none), whether lower is better, and (`success_only`) whether only runs that
    reached the goal count."""

    name: str
    get: Callable[[Table2Run], float]
    lower_is_better: bool = True
    success_only: bool = False
    fmt: str = ".3f"
    rate: bool = False
    """A 0/1 number: the table shows 'successes/runs', the paired differences the rate's."""


def pmi_metric(metric: str, component: str) -> Callable[[Table2Run], float]:
    return lambda r: r.pmi.get(metric, {}).get(component, math.nan)


def final_spearman(r: Table2Run) -> float:
    return r.costmap.final.score.spearman.estimate


def _final_mae(r: Table2Run) -> float:
    return r.costmap.final.score.mae.estimate


def _after_run(name: str, field: str) -> Callable[[Table2Run], float]:
    """The accuracy after the run on set `name` (NaN where the run scored none)."""

    def get(r: Table2Run) -> float:
        acc = r.accuracy.get("after_run", {}).get(name)
        return math.nan if acc is None else float(getattr(acc, field))

    return get


PMI_ROWS = tuple(
    Metric(f"{PMI_LABELS[m]} {c}", pmi_metric(m, c)) for m in PMI_METRICS for c in COMPONENTS
)
NAV_ROWS = (
    Metric("success (runs that reached the goal)", lambda r: float(r.success), False,
           fmt=".2f", rate=True),
    Metric("time s (successful runs)", lambda r: r.time_s, success_only=True, fmt=".1f"),
    Metric("path length m (successful runs)", lambda r: r.path_length_m, success_only=True,
           fmt=".1f"),
)  # fmt: skip
COSTMAP_ROWS = (
    Metric("costmap Spearman (final model)", final_spearman, lower_is_better=False, fmt=".2f"),
    Metric("costmap MAE (final model)", _final_mae, fmt=".3f"),
)
ACCURACY_ROWS = (
    Metric("adaptation: online held-out accuracy", _after_run("online_heldout", "accuracy"),
           lower_is_better=False),
    Metric("adaptation: online held-out MAE", _after_run("online_heldout", "mae")),
    Metric("forgetting: offline held-out accuracy", _after_run("offline_heldout", "accuracy"),
           lower_is_better=False),
    Metric("forgetting: offline held-out MAE", _after_run("offline_heldout", "mae")),
)  # fmt: skip
PAIRED_ROWS = (*PMI_ROWS, *NAV_ROWS, *COSTMAP_ROWS, *ACCURACY_ROWS)
HEADLINE = ("PMI-Max z", "PMI-abs-Top5% z")
"""Metrics whose pooled paired differences are also given as bullets (pairs won)."""


def metric_value(run: Table2Run, metric: Metric) -> float:
    if metric.success_only and not run.success:
        return math.nan
    return metric.get(run)


class RunIndex:
    """The requested runs, their stored results (typed) and where the runs stand (the
    engine's `Standing`), indexed for the report."""

    def __init__(
        self,
        results: Mapping[str, Mapping[str, JsonValue]],
        specs: Sequence[Table2Spec] | None,
        failures: Mapping[str, str] | None,
    ) -> None:
        stored = stored_runs(results)
        self.specs = list(specs) if specs is not None else [r.spec for r in stored.values()]
        self.results = {s.key(): stored[s.key()] for s in self.specs if s.key() in stored}
        self.standing = Standing(
            tuple(s.key() for s in self.specs),
            {k: dict(results[k]) for k in self.results},
            dict(failures or {}),
        )
        self.envs = list(dict.fromkeys(s.env for s in self.specs))
        order = {m: k for k, m in enumerate(STUDY_METHODS)}
        self.methods = sorted(dict.fromkeys(s.method for s in self.specs), key=order.__getitem__)
        self.trials = sorted({s.trial for s in self.specs})
        self.by_cell: dict[tuple[str, str], list[Table2Run]] = {}
        self.expected: Counter[tuple[str, str]] = Counter()
        for s in self.specs:
            self.expected[(s.env, s.method)] += 1
            if s.key() in self.results:
                self.by_cell.setdefault((s.env, s.method), []).append(self.results[s.key()].run)

    def values(self, env: str, method: str, metric: Metric) -> list[float]:
        return [metric_value(r, metric) for r in self.by_cell.get((env, method), [])]

    def paired_values(self, metric: Metric, pooled: bool) -> Values:
        """(cell, pair, method) -> value: cell = env (pair = trial), or 'all' (pair = env/trial)."""
        out: dict[tuple[str, str | int, str], float] = {}
        for s in self.specs:
            r = self.results.get(s.key())
            if r is None:
                continue
            cell, pair = ("all", f"{s.env}/{s.trial}") if pooled else (s.env, s.trial)
            out[(cell, pair, s.method)] = metric_value(r.run, metric)
        return out
