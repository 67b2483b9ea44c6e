"""Table III's report: `table3_<dataset>.md` (methods × corruption and memory, mean (sample
std) over the seeds, forgetting, paired differences by seed) and `results.json`, from the stored
run records. `metric_rows`, `paired_differences` and `paired_lines` take any study's specs with
`key()`, `method` and `seed` (`PairedSpec`: the terrain study's too), and the column of each
(`cell`: `table3_cell` for Table III's)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol, TypeVar

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.ocl.spec import RunSpec
from arte.metrics.stats import differences, finite, paired_table, pooled_lines
from arte.sweep import Result, Standing, command_lines
from arte.sweep.records import dumps


def _cell(values: list[float]) -> str:
    """'mean (std) n=k' of the finite fractions `values` in %, '(n=1)' for one, '—' for none."""
    pct = finite(values, 100.0)
    if not pct.size:
        return "—"
    if len(pct) == 1:
        return f"{pct[0]:.2f} (n=1)"
    return f"{pct.mean():.2f} ({pct.std(ddof=1):.2f}) n={len(pct)}"


class PairedSpec(Protocol):
    """What the tables read of a study's spec: its run's key, method and seed."""

    @property
    def method(self) -> str: ...

    @property
    def seed(self) -> int: ...

    def key(self) -> str: ...


S = TypeVar("S", bound=PairedSpec)


def table3_cell(spec: RunSpec) -> str:
    """The column of a Table III run: its corruption and memory."""
    return f"{spec.corruption} {spec.memory}"


def metric_rows(
    specs: Sequence[S],
    results: dict[str, Result],
    metric: str,
    cell: Callable[[S], str],
    header: str = "Method",
) -> list[str]:
    """Markdown table of `metric` (a fraction, shown in %): methods as rows, the cells
    (`cell(spec)`, in order of first appearance) as columns, mean (sample std) over the
    finished seeds, n = number of finished seeds. Specs need `key()` and `method`; any study's
    specs do (Table III's, the terrain study's)."""
    cells = list(dict.fromkeys(cell(s) for s in specs))
    methods = list(dict.fromkeys(s.method for s in specs))
    rows = [
        f"| {header} | " + " | ".join(cells) + " |",
        "|---|" + "---|" * len(cells),
    ]
    for meth in methods:
        values = [
            _cell([
                results[s.key()][metric]
                for s in specs
                if s.method == meth and cell(s) == c and s.key() in results
            ])
            for c in cells
        ]  # fmt: skip
        rows.append(f"| {meth.upper()} | " + " | ".join(values) + " |")
    return rows


def render_table(
    specs: Sequence[RunSpec],
    results: dict[str, Result],
    command: str,
    standing: Standing | None = None,
) -> str:
    """Markdown table laid out like the paper's Table III: methods as rows, corruption ×
    memory as columns, final accuracy (%) averaged over all tasks' test sets, mean (sample std)
    over the finished seeds, n = number of finished seeds; then the requested runs without a
    result (`standing`)."""
    seeds = sorted({s.seed for s in specs})
    dataset = specs[0].dataset if specs else "?"
    lines = [
        f"# Table III on {dataset}: final accuracy (%) over all tasks' test sets",
        "",
        f"Runs finished: {len(results)} of {len(specs)} "
        f"(seeds requested: {len(seeds)}; each cell shows mean (sample std) over its n seeds).",
        "",
    ]
    lines += metric_rows(specs, results, "final_accuracy", table3_cell)
    lines += ["", "Mean forgetting (%, lower is better):", ""]
    lines += metric_rows(specs, results, "forgetting", table3_cell)
    lines += paired_lines(specs, results, table3_cell)
    sps: dict[str, list[float]] = {}
    for s in specs:
        if s.key() in results:
            sps.setdefault(s.method, []).append(results[s.key()]["samples_per_s"])
    if sps:
        lines += ["", "Training speed, samples/s (mean over finished runs, 1 thread per run):", ""]
        lines += [f"- {m.upper()}: {np.mean(v):.1f}" for m, v in sps.items()]
    if standing is not None and standing.missing:
        lines += ["", *standing.missing_lines()]
    lines += ["", *command_lines(command, "the sweep")]
    return "\n".join(lines)


def _paired_values(
    specs: Sequence[S],
    results: dict[str, Result],
    cell: Callable[[S], str],
    metric: str,
) -> tuple[list[str], dict[tuple[str, int, str], float], list[str], list[int]]:
    """(methods, {(cell, seed, method): 100 x metric} of the finished runs, cells, seeds)."""
    methods = list(dict.fromkeys(s.method for s in specs))
    value = {
        (cell(s), s.seed, s.method): 100.0 * results[s.key()][metric]
        for s in specs
        if s.key() in results
    }
    cells = list(dict.fromkeys(cell(s) for s in specs))
    seeds = sorted({s.seed for s in specs})
    return methods, value, cells, seeds


def paired_differences(
    specs: Sequence[S],
    results: dict[str, Result],
    cell: Callable[[S], str],
    metric: str = "final_accuracy",
) -> dict[str, dict[str, list[float]]]:
    """The last method minus each other one, in points of `metric`, paired by (cell, seed)
    (same initial weights and stream): `{other method: {cell: [difference per seed, in seed
    order]}}`, only the seeds both finished (`metrics.stats.differences`). Specs need `key()`,
    `method` and `seed`."""
    methods, value, cells, seeds = _paired_values(specs, results, cell, metric)
    if len(methods) < 2:
        return {}
    new = methods[-1]
    return {m: {c: differences(value, c, new, m, seeds) for c in cells} for m in methods[:-1]}


def paired_lines(
    specs: Sequence[S],
    results: dict[str, Result],
    cell: Callable[[S], str],
    metric: str = "final_accuracy",
    what: str = "final accuracy",
) -> list[str]:
    """Markdown: the last method against each other one, paired by (cell, seed) (same initial
    weights and stream), difference of `metric` (`what` names it) in points: per cell, and over
    all pairs with its standard error and the pairs each side won."""
    methods, acc, cells, seeds = _paired_values(specs, results, cell, metric)
    if len(methods) < 2:
        return []
    new = methods[-1]
    rows, every = paired_table(acc, new, methods[:-1], cells, seeds)
    out = [
        "",
        f"Paired by seed: {new.upper()}'s {what} minus each other method's (points; "
        "mean over the seeds both finished, n = pairs):",
        "",
        *rows,
        "",
    ]
    return out + pooled_lines(every, new, "points")


def write_summary(
    out_dir: Path,
    specs: Sequence[RunSpec],
    results: dict[str, Result],
    command: str,
    standing: Standing | None = None,
) -> Path:
    """Rewrite `table3_<dataset>.md` and `results.json` from the finished runs; `standing`
    (default: these results, nothing failed) lists the requested runs without a result."""
    standing = standing or Standing(tuple(s.key() for s in specs), results, {})
    dataset = specs[0].dataset if specs else "none"
    table = out_dir / f"table3_{dataset}.md"
    atomic_write_text(table, render_table(specs, results, command, standing))
    payload = {
        "command": command,
        **standing.missing_doc(),
        "runs": [results[s.key()] for s in specs if s.key() in results],
    }
    atomic_write_text(out_dir / "results.json", dumps(payload))
    return table


__all__ = [
    "PairedSpec",
    "metric_rows",
    "paired_differences",
    "paired_lines",
    "render_table",
    "table3_cell",
    "write_summary",
]
