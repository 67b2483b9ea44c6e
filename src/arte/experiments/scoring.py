"""Score a costmap against the truth: predicted cost vs the felt cost measured at sample places.

The scoring convention (`to_scored`): a place the costmap marks lethal is never dropped, it
scores as the top cost; so does a place the robot could not cross (true cost +inf). A place the
costmap does not know (NaN predicted cost) is excluded and counted as unknown.

Scores are the Spearman rank correlation and the mean absolute error, each with a percentile
bootstrap 95 % interval over the places; a pooled score over several envs and seeds resamples
within each group (stratified), so that every resample keeps the groups' sizes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from scipy.stats import rankdata

from arte.core.errors import InputError
from arte.core.io import atomic_write_text
from arte.viz import save_figure

Stat = Callable[[np.ndarray, np.ndarray], float]
"""stat(pred, truth) -> float, on (M,) arrays."""

POOLED = "pooled"
"""The group name of a pooled score; `write_report` puts it last."""

_BATCH_ELEMENTS = 2_000_000
"""Bootstrap indices drawn and evaluated per chunk: bounds the memory to tens of MB."""


# --------------------------------------------------------------------------------------------
# statistics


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
    g: np.ndarray | None = None
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != p.shape:
            raise InputError(f"groups must have shape {p.shape}, got {g.shape}")
        g = g[ok]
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
# the scoring convention and one score


def to_scored(
    pred_cost: np.ndarray,
    pred_lethal: np.ndarray,
    truth_cost: np.ndarray,
    top_cost: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply the scoring convention: lethal places score as `top_cost`, never dropped.

    Args:
        pred_cost: (N,) predicted cost in [0, 1]; NaN where the costmap did not know the place
            (kept NaN: unknown). +inf counts as a lethal prediction.
        pred_lethal: (N,) bool, the costmap marks the place lethal (wins over a NaN cost).
        truth_cost: (N,) true cost on the same scale; +inf where the robot could not cross.
            NaN is an error: unmeasured places must be removed when places are chosen.
        top_cost: the score of a lethal place.

    Returns:
        (pred, truth): (N,) float64 each.
    """
    pc = np.asarray(pred_cost, dtype=np.float64)
    pl = np.asarray(pred_lethal)
    tc = np.asarray(truth_cost, dtype=np.float64)
    if pc.ndim != 1 or pc.shape != pl.shape or pc.shape != tc.shape:
        raise InputError(
            "pred_cost, pred_lethal and truth_cost must be (N,) of one length, got "
            f"{pc.shape}, {pl.shape} and {tc.shape}"
        )
    if pl.dtype != np.bool_:
        if pl.size and not (np.issubdtype(pl.dtype, np.number) and np.all((pl == 0) | (pl == 1))):
            raise InputError(f"pred_lethal must be bool, got dtype {pl.dtype}")
        pl = pl.astype(bool)
    if not math.isfinite(top_cost):
        raise InputError(f"top_cost must be finite, got {top_cost}")
    bad_truth = np.flatnonzero(np.isnan(tc) | np.isneginf(tc))
    if bad_truth.size:
        raise InputError(
            f"truth_cost has {bad_truth.size} NaN or -inf value(s) (first at index "
            f"{int(bad_truth[0])}); remove unmeasured places before scoring"
        )
    bad_pred = np.flatnonzero(np.isneginf(pc))
    if bad_pred.size:
        raise InputError(f"pred_cost is -inf at index {int(bad_pred[0])}")
    pred = np.where(pl | np.isposinf(pc), float(top_cost), pc)
    truth = np.where(np.isposinf(tc), float(top_cost), tc)
    return pred, truth


def _nan_to_none(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _interval_json(iv: Interval) -> dict[str, float | None]:
    return {"estimate": _nan_to_none(iv.estimate), "low": _nan_to_none(iv.low),
            "high": _nan_to_none(iv.high)}  # fmt: skip


@dataclass(frozen=True)
class PlaceScore:
    """One method's score on one group of places (or pooled).

    Attributes:
        method, group: labels.
        n: places scored (unknown ones excluded, lethal ones included).
        n_unknown: places excluded because the costmap did not know them.
        n_lethal_truth: scored places the robot could not cross.
        n_lethal_pred: scored places the costmap marks lethal.
        spearman, mae: estimate and 95 % bootstrap interval.
    """

    method: str
    group: str
    n: int
    n_unknown: int
    n_lethal_truth: int
    n_lethal_pred: int
    spearman: Interval
    mae: Interval

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types; NaN written as None."""
        return {
            "method": self.method,
            "group": self.group,
            "n": int(self.n),
            "n_unknown": int(self.n_unknown),
            "n_lethal_truth": int(self.n_lethal_truth),
            "n_lethal_pred": int(self.n_lethal_pred),
            "spearman": _interval_json(self.spearman),
            "mae": _interval_json(self.mae),
        }


def score(
    method: str,
    group: str,
    pred_cost: np.ndarray,
    pred_lethal: np.ndarray,
    truth_cost: np.ndarray,
    groups: np.ndarray | None = None,
    n_boot: int = 2000,
    seed: int = 0,
) -> PlaceScore:
    """Score (N,) predictions against (N,) truth under `to_scored`'s convention.

    Unknown places (NaN predicted cost, not lethal) are dropped and counted; Spearman and MAE
    are bootstrapped (stratified by the optional (N,) `groups`, e.g. env or seed, for a pooled
    score), both from the same `seed`.
    """
    pred, truth = to_scored(pred_cost, pred_lethal, truth_cost)
    lethal_pred = np.asarray(pred_lethal).astype(bool) | np.isposinf(
        np.asarray(pred_cost, dtype=np.float64)
    )
    lethal_truth = np.isposinf(np.asarray(truth_cost, dtype=np.float64))
    known = ~np.isnan(pred)
    g: np.ndarray | None = None
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != pred.shape:
            raise InputError(f"groups must have shape {pred.shape}, got {g.shape}")
        g = g[known]
    p, t = pred[known], truth[known]
    return PlaceScore(
        method=str(method),
        group=str(group),
        n=int(known.sum()),
        n_unknown=int((~known).sum()),
        n_lethal_truth=int((lethal_truth & known).sum()),
        n_lethal_pred=int((lethal_pred & known).sum()),
        spearman=bootstrap(spearman, p, t, groups=g, n_boot=n_boot, seed=seed),
        mae=bootstrap(mae, p, t, groups=g, n_boot=n_boot, seed=seed),
    )


# --------------------------------------------------------------------------------------------
# the report


def _fmt(iv: Interval) -> str:
    if math.isnan(iv.estimate):
        return "n/a"
    if math.isnan(iv.low) or math.isnan(iv.high):
        return f"{iv.estimate:.2f} [n/a]"
    return f"{iv.estimate:.2f} [{iv.low:.2f}, {iv.high:.2f}]"


def format_interval(iv: Interval) -> str:
    """'0.42 [0.31, 0.55]' (two decimals; 'n/a' where undefined), as the reports print it."""
    return _fmt(iv)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _order(scores: Sequence[PlaceScore]) -> tuple[list[str], list[str]]:
    methods = list(dict.fromkeys(s.method for s in scores))
    groups = list(dict.fromkeys(s.group for s in scores))
    if POOLED in groups:
        groups = [g for g in groups if g != POOLED] + [POOLED]
    return methods, groups


def _markdown(
    scores: Sequence[PlaceScore],
    title: str,
    notes: Sequence[str],
    table: dict[tuple[str, str], PlaceScore],
) -> str:
    methods, groups = _order(scores)
    head = ["Method"]
    for g in groups:
        head += [
            f"{g} Spearman [95 % CI]",
            f"{g} MAE [95 % CI]",
            f"{g} n (lethal truth/pred, unknown)",
        ]
    lines = [
        f"# {title}",
        "",
        "Predicted cost vs the true felt cost at the probed places: Spearman rank correlation and "
        "mean absolute error, each with a 95 % percentile bootstrap interval (resampled within "
        "each group for a pooled score). Lethal places score as the top cost; places the costmap "
        "did not know are excluded (unknown).",
        "",
        "| " + " | ".join(_md_cell(h) for h in head) + " |",
        "|" + "---|" * len(head),
    ]
    for m in methods:
        row = [m]
        for g in groups:
            s = table.get((m, g))
            if s is None:
                row += ["–", "–", "–"]
            else:
                row += [
                    _fmt(s.spearman),
                    _fmt(s.mae),
                    f"{s.n} ({s.n_lethal_truth}/{s.n_lethal_pred}, {s.n_unknown})",
                ]
        lines.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
    if notes:
        lines.append("")
        lines += [f"- {note}" for note in notes]
    return "\n".join(lines) + "\n"


def _figure(
    scores: Sequence[PlaceScore], title: str, table: dict[tuple[str, str], PlaceScore], path: Path
) -> Path:
    methods, groups = _order(scores)
    x = np.arange(len(groups), dtype=np.float64)
    width = min(0.8, 0.18 * len(methods))
    offsets = np.linspace(-width / 2, width / 2, len(methods)) if len(methods) > 1 else np.zeros(1)
    fig, axes = plt.subplots(1, 2, figsize=(max(9.0, 3.0 + 2.4 * len(groups)), 4.4))
    colors = plt.get_cmap("tab10")
    markers = "osD^vP*Xh<>"
    for panel, (ax, name) in enumerate(zip(axes, ("Spearman", "MAE"), strict=True)):
        for k, m in enumerate(methods):
            xs, ys, lo, hi = [], [], [], []
            for j, g in enumerate(groups):
                s = table.get((m, g))
                if s is None:
                    continue
                iv = s.spearman if panel == 0 else s.mae
                if math.isnan(iv.estimate):
                    continue
                xs.append(x[j] + offsets[k])
                ys.append(iv.estimate)
                known = not (math.isnan(iv.low) or math.isnan(iv.high))
                lo.append(max(iv.estimate - iv.low, 0.0) if known else 0.0)
                hi.append(max(iv.high - iv.estimate, 0.0) if known else 0.0)
            ax.errorbar(
                xs,
                ys,
                yerr=np.array([lo, hi]).reshape(2, -1),
                fmt=markers[k % len(markers)],
                color=colors(k % 10),
                ms=6,
                capsize=3,
                lw=1.2,
                label=m,
            )
        if panel == 0:
            ax.axhline(0.6, color="0.35", ls="--", lw=1.0, label="Spearman 0.6")
            ax.axhline(0.0, color="0.75", lw=0.8)
            ax.set_ylim(-1.05, 1.05)
            ax.set_ylabel("Spearman rank correlation (95 % CI)")
        else:
            ax.set_ylim(bottom=0.0)
            ax.set_ylabel("mean absolute error (95 % CI)")
        ax.set_title(name)
        ax.set_xticks(x, groups)
        ax.set_xlim(-0.6, len(groups) - 0.4)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8, framealpha=0.85)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(
    scores: Sequence[PlaceScore],
    out_dir: str | Path,
    title: str,
    notes: Sequence[str] = (),
) -> dict[str, Path]:
    """Write scores.md (table + notes), scores.json and scores.png (two panels) into `out_dir`.

    Methods and groups keep their order of first appearance, the group "pooled" goes last.
    Returns the paths by name: "md", "json", "png".
    """
    if not scores:
        raise InputError("write_report needs at least one PlaceScore, got none")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"out_dir {out} exists and is not a folder")
    table: dict[tuple[str, str], PlaceScore] = {}
    for s in scores:
        if not isinstance(s, PlaceScore):
            raise InputError(f"write_report takes PlaceScore values, got {type(s).__name__}")
        if (s.method, s.group) in table:
            raise InputError(f"two scores for method {s.method!r} on group {s.group!r}")
        table[(s.method, s.group)] = s
    out.mkdir(parents=True, exist_ok=True)
    notes = [str(n) for n in notes]
    doc = {"title": title, "notes": notes, "scores": [s.to_json() for s in scores]}
    return {
        "md": atomic_write_text(out / "scores.md", _markdown(scores, title, notes, table)),
        "json": atomic_write_text(
            out / "scores.json", json.dumps(doc, indent=2, allow_nan=False) + "\n"
        ),
        "png": _figure(scores, title, table, out / "scores.png"),
    }
