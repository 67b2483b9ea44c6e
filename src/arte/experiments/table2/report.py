"""Table II's report: `write_table2` lays the stored runs out as `table2.md`, `table2.json`
and Fig. 5 (`fig5.fig5`): per env and method the mean (std) over trials of every metric, the
costmaps pooled over trials, the routes, and the paired differences ARTE − each baseline."""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.data.scoring import PlaceScore, format_interval, score
from arte.experiments.table2.fig5 import fig5
from arte.experiments.table2.report_routes import route_lines
from arte.experiments.table2.runs_index import (
    ACCURACY_ROWS,
    COSTMAP_ROWS,
    HEADLINE,
    NAV_ROWS,
    PAIRED_ROWS,
    PMI_ROWS,
    Metric,
    RunIndex,
    final_spearman,
)
from arte.experiments.table2.spec import (
    NEW,
    Table2Spec,
    label,
)
from arte.metrics.stats import (
    finite,
    mean_std,
    paired_table,
    pooled_lines,
    summary,
)
from arte.sweep import command_lines
from arte.sweep.records import JsonObject, JsonValue, write_record

PairedDoc = dict[str, dict[str, dict[str, list[float]]]]
"""The paired differences' part of table2.json: by env (or "all envs"), by metric, by baseline,
every difference ARTE − baseline."""


def _bold_best(cells: list[str], means: list[float], lower: bool) -> list[str]:
    fin = [m for m in means if math.isfinite(m)]
    if len(fin) < 2:
        return cells
    best = min(fin) if lower else max(fin)
    return [
        f"**{c}**" if math.isfinite(m) and m == best else c
        for c, m in zip(cells, means, strict=True)
    ]


def _metric_table(study: RunIndex, env: str, rows: Sequence[Metric]) -> list[str]:
    methods = study.methods
    lines = [
        "| Metric | " + " | ".join(label(m) for m in methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for metric in rows:
        cells, means = [], []
        for m in methods:
            vals = study.values(env, m, metric)
            expected = study.expected[(env, m)]
            arr = finite(vals)
            if metric.rate:
                cells.append(f"{int(arr.sum())}/{arr.size}" if arr.size else "—")
            else:
                cells.append(mean_std(vals, metric.fmt, expected))
            means.append(float(arr.mean()) if arr.size else math.nan)
        cells = _bold_best(cells, means, metric.lower_is_better)
        lines.append(f"| {metric.name} | " + " | ".join(cells) + " |")
    return lines


def _pooled_costmap(
    study: RunIndex, env: str, method: str, which: str, n_boot: int
) -> PlaceScore | None:
    """`data.scoring.score` over every finished trial of (env, method), stratified by trial
    (None: no trial has scores of the same places as its truth)."""
    preds, lethals, truths, groups = [], [], [], []
    for r in study.by_cell.get((env, method), []):
        level = np.asarray(r.costmap.truth_level, np.float64)
        measured = ~np.isnan(level)
        side = r.costmap.final if which == "final" else r.costmap.planner
        pred = np.asarray(side.pred, np.float64)
        plethal = np.asarray(side.pred_lethal, bool)
        if pred.shape != level.shape or plethal.shape != level.shape:
            continue
        preds.append(pred[measured])
        lethals.append(plethal[measured])
        truths.append(level[measured])
        groups += [str(r.trial)] * int(measured.sum())
    if not preds:
        return None
    return score(
        method, env, np.concatenate(preds), np.concatenate(lethals), np.concatenate(truths),
        groups=np.asarray(groups), n_boot=n_boot,
    )  # fmt: skip


def _costmap_lines(study: RunIndex) -> tuple[list[str], JsonObject]:
    n_boot = min((s.n_boot for s in study.specs), default=2000)
    lines = [
        "| env | method | final model: Spearman [95 % CI] | final model: MAE [95 % CI] | "
        "per-trial Spearman mean (std) | planner's costmap: Spearman [95 % CI] | "
        "planner's costmap: MAE [95 % CI] | places n (lethal truth/pred, unknown) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    doc: JsonObject = {}
    per_trial = Metric("s", final_spearman, fmt=".2f")
    for env in study.envs:
        for m in study.methods:
            final = _pooled_costmap(study, env, m, "final", n_boot)
            planner = _pooled_costmap(study, env, m, "planner", n_boot)
            if final is None or planner is None:
                lines.append(f"| {env} | {label(m)} | — | — | — | — | — | — |")
                continue
            doc[f"{env}/{m}"] = {"final": final.to_json(), "planner": planner.to_json()}
            trial_cell = mean_std(study.values(env, m, per_trial), ".2f", study.expected[(env, m)])
            lines.append(
                f"| {env} | {label(m)} | {format_interval(final.spearman)} | {format_interval(final.mae)} | {trial_cell} | "
                f"{format_interval(planner.spearman)} | {format_interval(planner.mae)} | "
                f"{final.n} ({final.n_lethal_truth}/{final.n_lethal_pred}, {final.n_unknown}) |"
            )
    return lines, doc


def _reasons(study: RunIndex, env: str, method: str) -> str:
    c = Counter(r.reason for r in study.by_cell.get((env, method), []))
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "—"


def _paired_lines(study: RunIndex) -> tuple[list[str], PairedDoc]:
    """Per env (pairs = trials) and over all envs (pairs = env and trial): a table of ARTE's
    paired difference to each baseline, a row per metric; the pooled table's headline rows
    also as bullets (pairs won)."""
    if NEW not in study.methods or len(study.methods) < 2:
        return [], {}
    others = [m for m in study.methods if m != NEW]
    lines: list[str] = []
    doc: PairedDoc = {}
    for pooled, title in [(False, env) for env in study.envs] + [(True, "all envs")]:
        cell = "all" if pooled else title
        table: list[str] = []
        bullets: list[str] = []
        for metric in PAIRED_ROWS:
            values = study.paired_values(metric, pooled)
            pairs = sorted({p for (c, p, _) in values if c == cell}, key=str)
            better = "lower" if metric.lower_is_better else "higher"
            row_name = f"{metric.name} ({better} better)"
            rows, every = paired_table(
                values, NEW, others, [cell], pairs, label=label, head="metric",
                cell_label=_constant(row_name), with_se=True, fmt=metric.fmt,
            )  # fmt: skip
            table += rows[2:] if table else rows
            doc.setdefault(title, {})[metric.name] = {m: every[m] for m in others}
            if pooled and metric.name in HEADLINE:
                bullets += pooled_lines(every, NEW, metric.name, label=label, fmt=metric.fmt)
        pair_word = "env and trial" if pooled else "trial"
        lines += ["", f"### ARTE − each baseline, {title} (paired by {pair_word})", "", *table]
        if bullets:
            lines += ["", *bullets]
    return lines, doc


def _constant(text: str) -> Callable[[object], str]:
    """A cell label that names a row whatever its cell."""
    return lambda _cell: text


def write_table2(
    results: Mapping[str, Mapping[str, JsonValue]],
    out: str | os.PathLike[str],
    specs: Sequence[Table2Spec] | None = None,
    failures: Mapping[str, str] | None = None,
    command: str = "",
) -> dict[str, Path]:
    """Write `table2.md`, `table2.json` and `fig5_<env>.png` into `out` from the stored run
    records (`results` by key, as the engine returns them). `specs` are the requested runs
    (default: those of the results); a requested run without a result is counted as missing,
    one in `failures` (key -> error) as failed, and every cell says how many trials it holds."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    study = RunIndex(results, specs, failures)
    standing = study.standing
    trials_txt = ", ".join(str(t) for t in study.trials) or "none"
    lines = [
        "# Table II in simulation: PMI of start-to-goal navigation (lower is better)",
        "",
        f"Runs finished: {len(study.results)} of {len(study.specs)}; failed: "
        f"{len(standing.failed)}; not run yet: {len(standing.not_run)}. Trials: {trials_txt}. "
        "Each cell: mean (sample std) over the trials that finished; n=k where fewer than "
        "requested; bold: the best mean of the row.",
        "",
        "Protocol (docs/table2.md): per trial (= seed) the Off model learns 500 offline samples "
        "of the env; FT, ER, MIR and ARTE (ERU) start from it and first learn 500 online samples "
        "of the online world, then drive start to goal in it (RRTx + MPPI), learning on; Mean "
        "is the equal-weight C_n rule; Off stays frozen. PMI over the whole drive, timeouts "
        "included (see the success rate).",
    ]
    priors = sorted({str(s.prior) for s in study.specs})
    if priors != ["None"]:
        lines[-1] += (
            " Prior map: "
            + ", ".join(
                "the drive starts from the map of the online tour it learned from, priced by "
                "its model as it learns (the Oracles: from their truth)" if p == "tour"
                else "none" for p in priors
            )
            + "."
        )  # fmt: skip
    for env in study.envs:
        lines += ["", f"## {env}", "", *_metric_table(study, env, PMI_ROWS)]
    lines += ["", "## Navigation", ""]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, NAV_ROWS)]
        lines.append(
            "| endings | " + " | ".join(_reasons(study, env, m) for m in study.methods) + " |"
        )
        lines.append("")
    cm_lines, cm_doc = _costmap_lines(study)
    lines += [
        "## Costmap against the probe's felt cost after the run",
        "",
        "Places chosen from the trial before any model ran; truth on the class scale of the "
        "trial's Off bins (Mean's cost is the C_n average: its MAE is not on that scale). "
        "`final`: the final model over everything the run saw; `planner`: the fused global "
        "costmap the planner had at the end. Pooled over the trials (bootstrap stratified by "
        "trial); lethal places score as the top cost, unknown ones are excluded.",
        "",
        *cm_lines,
        "",
        "Per trial (mean (std) over the trials of each run's own score):",
        "",
    ]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, COSTMAP_ROWS), ""]
    lines += [
        "## Model accuracy after the run, on samples never learned from",
        "",
        "The online (adaptation) and offline (forgetting) tours of the held-out world (seed "
        "trial + 1) of the same env; C_r class accuracy (higher is better) and MAE of the "
        "expected cost on the class scale (lower is better). Mean: its C_n average read on "
        "the class scale.",
        "",
    ]
    for env in study.envs:
        lines += [f"### {env}", "", *_metric_table(study, env, ACCURACY_ROWS), ""]
    routes, route_doc = route_lines(study)
    lines += routes
    paired, paired_doc = _paired_lines(study)
    if paired:
        lines += [
            "## Paired differences: ARTE − each baseline, by trial",
            "",
            "Same trial = same worlds, seeds, Off model, planner and tracker seeds. Each cell: "
            "mean difference ± its standard error (n = pairs both finished). PMI, time, path "
            "length and MAE: lower is better (a negative difference favours ARTE); success, "
            "Spearman and accuracy: higher is better.",
            *paired,
            "",
        ]
    lines += standing.missing_lines()
    walls = [r.run.wall_s.get("total", math.nan) for r in study.results.values()]
    if study.results:
        arr = finite(walls)
        lines += [
            f"Wall time per run: mean {arr.mean():.0f} s, max {arr.max():.0f} s "
            f"({len(arr)} runs, one CPU each).",
            "",
        ]
    lines += command_lines(command)
    figs = fig5(study.envs, study.trials, study.specs, study.results, d)
    if figs:
        lines += ["Fig. 5: " + ", ".join(f"[{p.name}]({p.name})" for p in figs), ""]
    md = atomic_write_text(d / "table2.md", "\n".join(lines))

    def cell_doc(rows: Sequence[Metric]) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
        return {
            env: {
                metric.name: {
                    label(m): summary(study.values(env, m, metric)) for m in study.methods
                }
                for metric in rows
            }
            for env in study.envs
        }

    doc = {
        "command": command,
        **standing.missing_doc(),
        "table2": cell_doc(PMI_ROWS),
        "navigation": cell_doc(NAV_ROWS),
        "costmap": {"pooled": cm_doc, "per_trial": cell_doc(COSTMAP_ROWS)},
        "accuracy": cell_doc(ACCURACY_ROWS),
        "paired_differences": paired_doc,
        "routes": route_doc,
        "runs": [study.results[s.key()].to_json() for s in study.specs if s.key() in study.results],
    }
    js = write_record(d / "table2.json", doc)
    return {"md": md, "json": js, **{p.stem: p for p in figs}}


__all__ = [
    "ACCURACY_ROWS",
    "COSTMAP_ROWS",
    "NAV_ROWS",
    "PAIRED_ROWS",
    "PMI_ROWS",
    "Metric",
    "write_table2",
]
