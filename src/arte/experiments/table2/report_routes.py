"""The routes section of Table II's report: the band each run drove, what its maps said the
road and the detours cost, and the two Oracles' drives side by side."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from arte.experiments.table2.records import Table2Run
from arte.experiments.table2.routes import BESIDE_ROAD, DETOURS, ROAD, band
from arte.experiments.table2.runs_index import Metric, RunIndex, metric_value, pmi_metric
from arte.experiments.table2.spec import (
    NEW,
    OFFLINE_ORACLE,
    ORACLE,
    label,
)
from arte.metrics.stats import (
    mean_std,
    paired_summary,
)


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


def _by_trial(study: RunIndex, env: str) -> dict[str, dict[int, Table2Run]]:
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
    study: RunIndex, env: str, by_trial: dict[str, dict[int, Table2Run]]
) -> tuple[list[str], list[str], dict[str, Any]]:
    """The two Oracles of `env` side by side, per trial: each one's route, whether they differ
    and Offline Oracle − Oracle on PMI-abs-Top5% z (what adapting can win); returns the table's
    rows, the env's summary bits and its JSON (nothing unless both Oracles ran in `env`)."""
    on, off = by_trial.get(ORACLE, {}), by_trial.get(OFFLINE_ORACLE, {})
    if not on or not off:
        return [], [], {}
    top5 = Metric("top5", pmi_metric("top5", "z"))
    rows, diffs, per_trial = [], [], {}
    differ = both = 0
    for t in sorted(set(on) | set(off)):
        a, b = on.get(t), off.get(t)
        d = math.nan if a is None or b is None else metric_value(b, top5) - metric_value(a, top5)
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


def route_lines(study: RunIndex) -> tuple[list[str], dict[str, Any]]:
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
    top5 = Metric("top5", pmi_metric("top5", "z"))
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
            v = {m: np.array([metric_value(by_trial[m][t], top5) for t in ts]) for m in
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
