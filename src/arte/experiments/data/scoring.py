"""Score a costmap against the truth: predicted cost vs the felt cost measured at sample places.

The scoring convention (`to_scored`): a place the costmap marks lethal is never dropped, it
scores as the top cost; so does a place the robot could not cross (true cost +inf). A place the
costmap does not know (NaN predicted cost) is excluded and counted as unknown.

Scores are the Spearman rank correlation and the mean absolute error, each with a percentile
bootstrap 95 % interval over the places; a pooled score over several envs and seeds resamples
within each group (stratified), so that every resample keeps the groups' sizes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_json, atomic_write_text
from arte.metrics.stats import Interval, bootstrap, kept_groups, mae, spearman
from arte.sweep.records import Record
from arte.viz import save_figure

POOLED = "pooled"
"""The group name of a pooled score; `write_report` puts it last."""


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


@dataclass(frozen=True)
class PlaceScore(Record):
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
    g = kept_groups(groups, known)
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


def format_interval(iv: Interval) -> str:
    """'0.42 [0.31, 0.55]' (two decimals; 'n/a' where undefined), as the reports print it."""
    if math.isnan(iv.estimate):
        return "n/a"
    if math.isnan(iv.low) or math.isnan(iv.high):
        return f"{iv.estimate:.2f} [n/a]"
    return f"{iv.estimate:.2f} [{iv.low:.2f}, {iv.high:.2f}]"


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
    tail: Sequence[str] = (),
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
                    format_interval(s.spearman),
                    format_interval(s.mae),
                    f"{s.n} ({s.n_lethal_truth}/{s.n_lethal_pred}, {s.n_unknown})",
                ]
        lines.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
    if notes:
        lines.append("")
        lines += [f"- {note}" for note in notes]
    if tail:
        lines += ["", *tail]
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
    tail: Sequence[str] = (),
) -> dict[str, Path]:
    """Write scores.md (table + notes, then the Markdown lines `tail`), scores.json and
    scores.png (two panels) into `out_dir`.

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
        "md": atomic_write_text(out / "scores.md", _markdown(scores, title, notes, table, tail)),
        "json": atomic_write_json(out / "scores.json", doc, indent=2, newline=True),
        "png": _figure(scores, title, table, out / "scores.png"),
    }
