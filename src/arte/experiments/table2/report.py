"""Table II's report: `write_table2` lays the stored runs out as `table2.md`, `table2.json`
and Fig. 5 (`fig5.fig5`): per env and method the mean (std) over trials of every metric, the
costmaps pooled over trials, the routes, and the paired differences ARTE − each baseline."""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.data.scoring import PlaceScore, format_interval, score
from arte.experiments.table2.fig5 import fig5
from arte.experiments.table2.records import Table2Run, stored_runs
from arte.experiments.table2.routes import BESIDE_ROAD, DETOURS, ROAD, band
from arte.experiments.table2.spec import (
    NEW,
    OFFLINE_ORACLE,
    ORACLE,
    PMI_LABELS,
    PMI_METRICS,
    STUDY_METHODS,
    Table2Spec,
    label,
)
from arte.metrics.pmi import COMPONENTS
from arte.metrics.stats import (
    finite,
    mean_std,
    paired_summary,
    paired_table,
    pooled_lines,
    summary,
)
from arte.sweep import Standing, command_lines
from arte.sweep.records import write_record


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


def _pmi(metric: str, component: str) -> Callable[[Table2Run], float]:
    return lambda r: r.pmi.get(metric, {}).get(component, math.nan)


def _final_spearman(r: Table2Run) -> float:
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
    Metric(f"{PMI_LABELS[m]} {c}", _pmi(m, c)) for m in PMI_METRICS for c in COMPONENTS
)
NAV_ROWS = (
    Metric("success (runs that reached the goal)", lambda r: float(r.success), False,
           fmt=".2f", rate=True),
    Metric("time s (successful runs)", lambda r: r.time_s, success_only=True, fmt=".1f"),
    Metric("path length m (successful runs)", lambda r: r.path_length_m, success_only=True,
           fmt=".1f"),
)  # fmt: skip
COSTMAP_ROWS = (
    Metric("costmap Spearman (final model)", _final_spearman, lower_is_better=False, fmt=".2f"),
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


def _value(run: Table2Run, metric: Metric) -> float:
    if metric.success_only and not run.success:
        return math.nan
    return metric.get(run)


class _Study:
    """The requested runs, their stored results (typed) and where the runs stand (the
    engine's `Standing`), indexed for the report."""

    def __init__(
        self,
        results: Mapping[str, Mapping[str, Any]],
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
        return [_value(r, metric) for r in self.by_cell.get((env, method), [])]

    def paired_values(self, metric: Metric, pooled: bool) -> dict[tuple[Any, Any, str], float]:
        """(cell, pair, method) -> value: cell = env (pair = trial), or 'all' (pair = env/trial)."""
        out: dict[tuple[Any, Any, str], float] = {}
        for s in self.specs:
            r = self.results.get(s.key())
            if r is None:
                continue
            cell, pair = ("all", f"{s.env}/{s.trial}") if pooled else (s.env, s.trial)
            out[(cell, pair, s.method)] = _value(r.run, metric)
        return out


def _bold_best(cells: list[str], means: list[float], lower: bool) -> list[str]:
    fin = [m for m in means if math.isfinite(m)]
    if len(fin) < 2:
        return cells
    best = min(fin) if lower else max(fin)
    return [
        f"**{c}**" if math.isfinite(m) and m == best else c
        for c, m in zip(cells, means, strict=True)
    ]


def _metric_table(study: _Study, env: str, rows: Sequence[Metric]) -> list[str]:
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
    study: _Study, env: str, method: str, which: str, n_boot: int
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


def _costmap_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    n_boot = min((s.n_boot for s in study.specs), default=2000)
    lines = [
        "| env | method | final model: Spearman [95 % CI] | final model: MAE [95 % CI] | "
        "per-trial Spearman mean (std) | planner's costmap: Spearman [95 % CI] | "
        "planner's costmap: MAE [95 % CI] | places n (lethal truth/pred, unknown) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    doc: dict[str, Any] = {}
    per_trial = Metric("s", _final_spearman, fmt=".2f")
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


def _road_minus(bc: Mapping[str, float | None], others: Sequence[str]) -> float | None:
    """The road's cost minus the mean of `others` bands' in one map's `band_costs` (None where
    the map knew none of them, or the record has none of them: written before they were)."""
    road = bc.get(ROAD)
    vals = [float(v) for v in (bc.get(k) for k in others) if v is not None]
    if road is None or not vals:
        return None
    return float(road) - float(np.mean(vals))


ROAD_GAPS = (("road − detour", "road_minus_detour", DETOURS),
             ("road − beside the road", "road_minus_beside_road", BESIDE_ROAD))  # fmt: skip
"""The band-cost differences of the routes section: (row label, JSON key, the other bands)."""


def _by_trial(study: _Study, env: str) -> dict[str, dict[int, Table2Run]]:
    """{method: {trial: run}} of the finished runs of `env`."""
    out: dict[str, dict[int, Table2Run]] = {}
    for s in study.specs:
        rec = study.results.get(s.key())
        if rec is not None and s.env == env:
            out.setdefault(s.method, {})[s.trial] = rec.run
    return out


def _route_text(run: Table2Run | None) -> str:
    """'<band> (<median y> m)' of a run's route ('—': no run; the band alone: no median)."""
    if run is None:
        return "—"
    y = run.route.median_y_m if run.route is not None else None
    return band(run.route) + (f" ({y:+.1f} m)" if y is not None else "")


def _oracle_pair(
    study: _Study, env: str, by_trial: dict[str, dict[int, Table2Run]]
) -> tuple[list[str], list[str], dict[str, Any]]:
    """The two Oracles of `env` side by side, per trial: each one's route, whether they differ
    and Offline Oracle − Oracle on PMI-abs-Top5% z (what adapting can win); returns the table's
    rows, the env's summary bits and its JSON (nothing unless both Oracles ran in `env`)."""
    on, off = by_trial.get(ORACLE, {}), by_trial.get(OFFLINE_ORACLE, {})
    if not on or not off:
        return [], [], {}
    top5 = Metric("top5", _pmi("top5", "z"))
    rows, diffs, per_trial = [], [], {}
    differ = both = 0
    for t in sorted(set(on) | set(off)):
        a, b = on.get(t), off.get(t)
        d = math.nan if a is None or b is None else _value(b, top5) - _value(a, top5)
        differs: bool | None = None
        if a is not None and b is not None:
            both += 1
            differs = band(a.route) != band(b.route)
            differ += differs
        if math.isfinite(d):
            diffs.append(d)
        rows.append(
            f"| {env} | {t} | {_route_text(a)} | {_route_text(b)} | "
            f"{'—' if differs is None else ('yes' if differs else 'no')} | "
            f"{f'{d:+.3f}' if math.isfinite(d) else '—'} |"
        )
        per_trial[str(t)] = {
            "oracle_route": None if a is None or a.route is None else a.route.to_json(),
            "offline_oracle_route": None if b is None or b.route is None else b.route.to_json(),
            "routes_differ": differs,
            "offline_minus_oracle_top5_z": d,
        }
    gap = paired_summary(diffs)
    if diffs:
        se = f" ± {gap['se']:.3f}" if len(diffs) >= 2 else ""
        win = f"Offline Oracle − Oracle {gap['mean']:+.3f}{se} PMI-abs-Top5% z (n={len(diffs)})"
    else:
        win = "Offline Oracle − Oracle: no trial both finished with a PMI"
    bits = [
        f"{win}, what adapting can win",
        f"the Oracles' routes differ in {differ} of {both} trials",
    ]
    doc = {"offline_minus_oracle_top5_z": gap, "routes_differ": [differ, both], "trials": per_trial}
    return rows, bits, doc


def _route_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    """Which band each method drove (per env), what each planner map says the routes cost, in
    how many trials ARTE's band differs from Off's, how much of the Oracle's PMI-abs-Top5% gain
    over Off and Mean ARTE achieves, and the two Oracles side by side (Offline Oracle − Oracle:
    what adapting can win; their routes per trial)."""
    if not study.results:
        return [], {}
    lines = [
        "## Routes and the Oracle",
        "",
        "Route: where a drive keeps to over |x| <= 10 m, by its median y: the road (|y| <= 3 "
        "m), beside it (3-7 m), or a detour band (north, south; |y| >= 7 m). "
        "Oracle: the same planner and tracker on the simulator's true felt cost per terrain "
        "class (`arte.experiments.oracle`): the bound of a learned costmap. Offline Oracle: the "
        "same, with each class's felt cost probed in the offline condition of the same world, "
        "driving the online world: the best a model that never learns online can do, so "
        "Offline Oracle − Oracle is what adapting can win. ARTE's share of the "
        "Oracle's gain: (baseline − ARTE) / (baseline − Oracle) of the mean PMI-abs-Top5% z "
        "over the trials all three finished (1: as good as the Oracle, 0: no better than the "
        "baseline; undefined where the Oracle gains nothing).",
        "",
        "| env | " + " | ".join(label(m) for m in study.methods) + " |",
        "|---|" + "---|" * len(study.methods),
    ]
    doc: dict[str, Any] = {}
    top5 = Metric("top5", _pmi("top5", "z"))
    for env in study.envs:
        cells = []
        for m in study.methods:
            c = Counter(band(r.route) for r in study.by_cell.get((env, m), []))
            cells.append(", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "—")
            doc.setdefault(env, {}).setdefault("bands", {})[label(m)] = dict(c)
        lines.append(f"| {env} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "What each costmap says the routes cost: the mean cost of the planner's final map over "
        "the road's middle stretch (|x| <= 13 m, |y| <= 1.5 m) minus that over the two detour "
        "bands (y = ±10 m) and minus that over the two strips beside the road (3.5-6.5 m off "
        "its centre line, either side), mean (std) over trials; > 0: the road looks costlier, "
        "a reason to leave it. —: no run of the cell recorded those bands (records from before "
        "issue 29 have no strips beside the road).",
        "",
        "| env | planner map | " + " | ".join(label(m) for m in study.methods) + " |",
        "|---|---|" + "---|" * len(study.methods),
    ]
    for env in study.envs:
        for name, key, others in ROAD_GAPS:
            cells = []
            for m in study.methods:
                runs = study.by_cell.get((env, m), [])
                gaps = [
                    g
                    for r in runs
                    if (g := _road_minus((r.band_costs or {}).get("planner", {}), others))
                    is not None
                ]
                cells.append(mean_std(gaps, "+.3f", len(runs)))
                doc.setdefault(env, {}).setdefault(key, {})[label(m)] = gaps
            lines.append(f"| {env} | {name} | " + " | ".join(cells) + " |")
    lines.append("")
    oracle_rows: list[str] = []
    for env in study.envs:
        by_trial = _by_trial(study, env)
        bits = []
        if NEW in by_trial and "off" in by_trial:
            both = sorted(set(by_trial[NEW]) & set(by_trial["off"]))
            differ = sum(
                band(by_trial[NEW][t].route) != band(by_trial["off"][t].route) for t in both
            )
            bits.append(f"ARTE's route differs from Off's in {differ} of {len(both)} trials")
            doc[env]["arte_off_routes_differ"] = [differ, len(both)]
        for base in ("off", "mean"):
            if not all(m in by_trial for m in (NEW, base, ORACLE)):
                continue
            ts = sorted(set(by_trial[NEW]) & set(by_trial[base]) & set(by_trial[ORACLE]))
            v = {m: np.array([_value(by_trial[m][t], top5) for t in ts]) for m in
                 (NEW, base, ORACLE)}  # fmt: skip
            ok = np.isfinite(v[NEW]) & np.isfinite(v[base]) & np.isfinite(v[ORACLE])
            if not ok.any():
                continue
            gain = float(np.mean(v[base][ok] - v[ORACLE][ok]))
            got = float(np.mean(v[base][ok] - v[NEW][ok]))
            share = got / gain if gain > 0 else math.nan
            doc[env][f"oracle_gain_over_{base}"] = {"oracle": gain, "arte": got, "share": share,
                                                  "n": int(ok.sum())}  # fmt: skip
            share_txt = f"{share:.2f}" if math.isfinite(share) else "undefined"
            bits.append(
                f"Oracle gain over {label(base)} {gain:+.3f}, ARTE's {got:+.3f}: share "
                f"{share_txt} (n={int(ok.sum())})"
            )
        rows, pair_bits, pair_doc = _oracle_pair(study, env, by_trial)
        if pair_doc:
            oracle_rows += rows
            bits += pair_bits
            doc[env]["oracles"] = pair_doc
        if bits:
            lines.append(f"- {env}: " + "; ".join(bits) + ".")
    if oracle_rows:
        lines += [
            "",
            "The two Oracles per trial: each one's route (band, median y) and Offline Oracle − "
            "Oracle on PMI-abs-Top5% z (> 0: the online truth rides smoother; what adapting "
            "can win in that trial).",
            "",
            "| env | trial | Oracle's route | Offline Oracle's route | routes differ | "
            "Offline Oracle − Oracle PMI-abs-Top5% z |",
            "|---|---|---|---|---|---|",
            *oracle_rows,
        ]
    lines.append("")
    return lines, doc


def _reasons(study: _Study, env: str, method: str) -> str:
    c = Counter(r.reason for r in study.by_cell.get((env, method), []))
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "—"


def _paired_lines(study: _Study) -> tuple[list[str], dict[str, Any]]:
    """Per env (pairs = trials) and over all envs (pairs = env and trial): a table of ARTE's
    paired difference to each baseline, a row per metric; the pooled table's headline rows
    also as bullets (pairs won)."""
    if NEW not in study.methods or len(study.methods) < 2:
        return [], {}
    others = [m for m in study.methods if m != NEW]
    lines: list[str] = []
    doc: dict[str, Any] = {}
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
    results: Mapping[str, Mapping[str, Any]],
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
    study = _Study(results, specs, failures)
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
    route_lines, route_doc = _route_lines(study)
    lines += route_lines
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

    def cell_doc(rows: Sequence[Metric]) -> dict[str, Any]:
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
