"""Paired differences: a new method against each other one, matched by a pair id.

A study's runs of two methods that share everything but the method (the same seed or trial:
the same initial weights, stream, world, planner seed) form a pair; the difference within a
pair removes what the pair shares, so a small effect shows where the spread between pairs
would hide it. Used by the Table III report (`ocl.runner`, pairs = seeds) and the Table II
report (`table2`, pairs = trials).

`values` maps (cell, pair, method) to a number; a cell is a row of the table (a corruption and
memory, an environment and metric). Pairs where either side is missing or not finite are left
out and the cell says how many remain (n).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

import numpy as np

Values = Mapping[tuple[Any, Any, str], float]


def differences(
    values: Values, cell: Hashable, new: str, other: str, pairs: Sequence[Hashable]
) -> list[float]:
    """new - other in `cell` for every pair both have (finite), in the order of `pairs`."""
    out = []
    for p in pairs:
        a, b = values.get((cell, p, new)), values.get((cell, p, other))
        if a is None or b is None:
            continue
        d = float(a) - float(b)
        if math.isfinite(d):
            out.append(d)
    return out


def standard_error(d: Sequence[float]) -> float:
    """Standard error of the mean of `d` (sample std / sqrt(n)); NaN for fewer than 2."""
    if len(d) < 2:
        return math.nan
    arr = np.asarray(d, dtype=np.float64)
    return float(arr.std(ddof=1) / math.sqrt(arr.size))


def _cell(d: Sequence[float], with_se: bool, fmt: str) -> str:
    if not d:
        return "—"
    mean = float(np.mean(d))
    if with_se and len(d) >= 2:
        return f"{mean:+{fmt}} ± {standard_error(d):{fmt}} (n={len(d)})"
    if with_se:
        return f"{mean:+{fmt}} (n={len(d)})"
    return f"{mean:+{fmt}} n={len(d)}"


def paired_table(
    values: Values,
    new: str,
    others: Sequence[str],
    cells: Sequence[Hashable],
    pairs: Sequence[Hashable],
    *,
    label: Callable[[str], str] = str.upper,
    cell_label: Callable[[Hashable], str] = str,
    head: str = "cell",
    with_se: bool = False,
    fmt: str = ".2f",
) -> tuple[list[str], dict[str, list[float]]]:
    """Markdown rows (header, separator, one row per cell) of the mean difference new - other
    per cell and other method (`with_se`: "± standard error (n=k)"; else "n=k"), and every
    difference per other method over all cells (for `pooled_lines`)."""
    rows = [
        f"| {head} | " + " | ".join(f"{label(new)} − {label(m)}" for m in others) + " |",
        "|---|" + "---|" * len(others),
    ]
    every: dict[str, list[float]] = {m: [] for m in others}
    for cell in cells:
        row = []
        for m in others:
            d = differences(values, cell, new, m, pairs)
            every[m] += d
            row.append(_cell(d, with_se, fmt))
        rows.append(f"| {cell_label(cell)} | " + " | ".join(row) + " |")
    return rows, every


def pooled_lines(
    every: Mapping[str, Sequence[float]],
    new: str,
    unit: str,
    *,
    label: Callable[[str], str] = str.upper,
    fmt: str = ".2f",
) -> list[str]:
    """One Markdown bullet per other method with at least 2 pairs: the mean difference over
    all of them, its standard error, and the pairs each side won."""
    out = []
    for m, d in every.items():
        if len(d) < 2:
            continue
        arr = np.asarray(d, dtype=np.float64)
        out.append(
            f"- {label(new)} − {label(m)} over all {len(arr)} pairs: {arr.mean():+{fmt}} {unit} "
            f"(standard error {standard_error(d):{fmt}}); {label(new)} higher in "
            f"{(arr > 0).sum()}, lower in {(arr < 0).sum()}, equal in {(arr == 0).sum()}."
        )
    return out


__all__ = ["differences", "paired_table", "pooled_lines", "standard_error"]
