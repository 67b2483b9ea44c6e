"""The statistics every study shares: rank correlation and error, the bootstrap, mean and
spread over runs, and paired differences.

- `spearman`, `mae`: of two (N,) arrays over their finite pairs; `bootstrap`: a percentile
  interval of either (or any `Stat`), vectorised for those two, optionally stratified.
- `finite`, `summary`, `mean_std`, `finite_mean`: a metric over a study's runs (NaNs, a run
  that had nothing to measure, left out), as a report's JSON cell or Markdown text.
- paired differences: a study's runs of two methods that share everything but the method (the
  same seed or trial: the same initial weights, stream, world, planner seed) form a pair; the
  difference within a pair removes what the pair shares, so a small effect shows where the
  spread between pairs would hide it. `values` maps (cell, pair, method) to a number; a cell is
  a row of the table (a corruption and memory, an environment and metric). Pairs where either
  side is missing or not finite are left out and the cell says how many remain (n).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.stats import rankdata

from arte.core.errors import InputError

Stat = Callable[[np.ndarray, np.ndarray], float]
"""stat(pred, truth) -> float, on (M,) arrays."""

_BATCH_ELEMENTS = 2_000_000
"""Bootstrap indices drawn and evaluated per chunk: bounds the memory to tens of MB."""


def _finite_pairs(a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(a, dtype=np.float64).ravel()
    y = np.asarray(b, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise InputError(f"the two sides must have the same length, got {x.size} and {y.size}")
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok]


def spearman(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Spearman rank correlation of (N,) `a` and `b`, average ranks for ties.

    Pairs where either side is not finite are ignored; NaN if fewer than 3 pairs remain or if
    either side is constant.
    """
    x, y = _finite_pairs(a, b)
    if x.size < 3 or np.all(x == x[0]) or np.all(y == y[0]):
        return math.nan
    rx = rankdata(x) - (x.size + 1) / 2.0
    ry = rankdata(y) - (y.size + 1) / 2.0
    den = math.sqrt(float(rx @ rx) * float(ry @ ry))
    return float(np.clip(float(rx @ ry) / den, -1.0, 1.0))


def mae(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Mean absolute error of (N,) `a` vs `b` over the finite pairs; NaN if there are none."""
    x, y = _finite_pairs(a, b)
    if x.size == 0:
        return math.nan
    return float(np.mean(np.abs(x - y)))


def _ranks_batch(codes: np.ndarray, n_unique: int) -> np.ndarray:
    """Average ranks (1-based) along each row of (B, M) `codes`, integer codes of sorted values."""
    b = codes.shape[0]
    flat = codes + (np.arange(b)[:, None] * n_unique)
    counts = np.bincount(flat.ravel(), minlength=b * n_unique).reshape(b, n_unique)
    below = np.cumsum(counts, axis=1) - counts
    avg = below + (counts + 1) / 2.0
    return np.take_along_axis(avg, codes, axis=1)


def _spearman_batch(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """`spearman(x[i], y[i])` for each row i of (B, M) `idx`, at once: (B,)."""
    ux, cx = np.unique(x, return_inverse=True)
    uy, cy = np.unique(y, return_inverse=True)
    kx, ky = cx.ravel()[idx], cy.ravel()[idx]
    m = idx.shape[1]
    rx = _ranks_batch(kx, ux.size) - (m + 1) / 2.0
    ry = _ranks_batch(ky, uy.size) - (m + 1) / 2.0
    num = np.einsum("ij,ij->i", rx, ry)
    den = np.sqrt(np.einsum("ij,ij->i", rx, rx) * np.einsum("ij,ij->i", ry, ry))
    constant = (kx.min(axis=1) == kx.max(axis=1)) | (ky.min(axis=1) == ky.max(axis=1))
    out = np.full(idx.shape[0], np.nan)
    ok = ~constant & (m >= 3)
    out[ok] = np.clip(num[ok] / den[ok], -1.0, 1.0)
    return out


def _mae_batch(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.abs(x - y)[idx].mean(axis=1)


_BATCHED: dict[Stat, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {
    spearman: _spearman_batch,
    mae: _mae_batch,
}


class Interval(NamedTuple):
    """A point estimate and its bootstrap interval."""

    estimate: float
    low: float
    high: float


def _resample_chunks(
    strata: list[np.ndarray], n: int, n_boot: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """(b, n) index arrays, `n_boot` rows in all, each row resampled within every stratum."""
    per_chunk = max(1, _BATCH_ELEMENTS // max(n, 1))
    chunks = []
    done = 0
    while done < n_boot:
        b = min(per_chunk, n_boot - done)
        cols = [
            members[rng.integers(0, members.size, size=(b, members.size))] for members in strata
        ]
        chunks.append(np.concatenate(cols, axis=1))
        done += b
    return chunks


def kept_groups(groups: npt.ArrayLike | None, keep: np.ndarray) -> np.ndarray | None:
    """The (N,) group labels `groups` of the places that `keep` (an (N,) bool mask) keeps, or
    None without labels; InputError when the labels are not one per place."""
    if groups is None:
        return None
    g = np.asarray(groups)
    if g.shape != keep.shape:
        raise InputError(f"groups must have shape {keep.shape}, got {g.shape}")
    return g[keep]


def bootstrap(
    stat: Stat,
    pred: np.ndarray,
    truth: np.ndarray,
    groups: np.ndarray | None = None,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> Interval:
    """Percentile bootstrap of `stat(pred, truth)` over the places.

    Args:
        stat: a function of two (M,) arrays; `spearman` and `mae` are evaluated vectorised.
        pred, truth: (N,) values. Pairs where either is not finite are dropped first (so every
            resample has the same size).
        groups: optional (N,) labels: the resampling is stratified, each group is resampled
            with replacement within itself and keeps its size.
        n_boot: resamples.
        level: the interval's coverage, in (0, 1).
        seed: seeds the `numpy.random.Generator` that draws the resamples.

    Resamples where the stat is NaN are skipped; if more than half are NaN the interval is
    (estimate, nan, nan).
    """
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    if p.ndim != 1 or p.shape != t.shape:
        raise InputError(f"pred and truth must be (N,) of one length, got {p.shape} and {t.shape}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int | np.integer) or n_boot < 1:
        raise InputError(f"n_boot must be a positive integer, got {n_boot!r}")
    if not 0.0 < level < 1.0:
        raise InputError(f"level must lie in (0, 1), got {level}")
    ok = np.isfinite(p) & np.isfinite(t)
    g = kept_groups(groups, ok)
    p, t = p[ok], t[ok]
    n = p.size
    estimate = float(stat(p, t))
    if n == 0:
        return Interval(estimate, math.nan, math.nan)
    if g is None:
        strata = [np.arange(n)]
    else:
        _, codes = np.unique(g, return_inverse=True)
        codes = codes.ravel()
        strata = [np.flatnonzero(codes == k) for k in range(int(codes.max()) + 1)]
    rng = np.random.default_rng(seed)
    batched = _BATCHED.get(stat)
    values: list[np.ndarray] = []
    for idx in _resample_chunks(strata, n, int(n_boot), rng):
        if batched is not None:
            values.append(batched(p, t, idx))
        else:
            values.append(np.array([stat(p[row], t[row]) for row in idx], dtype=np.float64))
    boot = np.concatenate(values)
    good = boot[~np.isnan(boot)]
    if good.size * 2 < boot.size:
        return Interval(estimate, math.nan, math.nan)
    tail = (1.0 - level) / 2.0 * 100.0
    low, high = np.percentile(good, [tail, 100.0 - tail])
    return Interval(estimate, float(low), float(high))


# --------------------------------------------------------------------------------------------
# a metric over runs


def finite(values: npt.ArrayLike, scale: float = 1.0) -> np.ndarray:
    """The finite values of `values` × `scale` (scaled first), as float64."""
    arr = scale * np.asarray(values, dtype=np.float64)
    return arr[np.isfinite(arr)]


def finite_mean(values: npt.ArrayLike) -> float:
    """Mean of the finite values; NaN where none is (a constant prediction has no rank)."""
    arr = finite(values)
    return float(arr.mean()) if arr.size else math.nan


def summary(values: npt.ArrayLike, scale: float = 1.0) -> dict[str, float]:
    """{"mean", "std" (sample), "n"} of the finite values × `scale` (100: fractions as %);
    NaN mean without values, NaN std with fewer than 2."""
    arr = finite(values, scale)
    return {
        "mean": float(arr.mean()) if arr.size else math.nan,
        "std": float(arr.std(ddof=1)) if arr.size > 1 else math.nan,
        "n": int(arr.size),
    }


def mean_std(values: npt.ArrayLike, fmt: str, expected: int) -> str:
    """'mean (std)' over the finite values (sample std, '–' for one value, '—' for none) in
    format `fmt`, with ' n=k' when k < `expected` values are finite."""
    arr = finite(values)
    if arr.size == 0:
        return "—"
    std = f"{arr.std(ddof=1):{fmt}}" if arr.size > 1 else "–"
    tail = f" n={arr.size}" if arr.size < expected else ""
    return f"{arr.mean():{fmt}} ({std}){tail}"


# --------------------------------------------------------------------------------------------
# paired differences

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


def paired_summary(d: Sequence[float]) -> dict[str, Any]:
    """{"diffs", "mean", "se" (standard error), "n"} of paired differences `d` (a report's cell)."""
    arr = np.asarray(d, dtype=np.float64)
    return {
        "diffs": arr.tolist(),
        "mean": float(arr.mean()) if arr.size else math.nan,
        "se": standard_error(arr.tolist()),
        "n": int(arr.size),
    }


__all__ = [
    "Interval",
    "Stat",
    "Values",
    "bootstrap",
    "differences",
    "finite",
    "finite_mean",
    "kept_groups",
    "mae",
    "mean_std",
    "paired_summary",
    "paired_table",
    "pooled_lines",
    "spearman",
    "standard_error",
    "summary",
]
