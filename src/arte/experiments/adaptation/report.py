"""The adaptation study's report: adaptation.md, adaptation.json and adaptation.png over
the stored runs (read as `AdaptRun`s), and the paired differences and targets they hold."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.adaptation.spec import LABELS, METHODS, AdaptRow, AdaptRun
from arte.metrics.stats import summary
from arte.sweep import Result, Standing
from arte.sweep.records import dumps

CONTRASTS = ("north", "south", "beside_north", "beside_south")
"""The bands the road is compared with: road − band, the median expected cost's difference."""


def _value(row: AdaptRow, what: str) -> float:
    """A row's figure: a Spearman ("online", "offline", "views") or a contrast
    ("road-<band>" of the samples' bands, "view:road-<band>" of the views')."""
    if what.startswith("view:") or what.startswith("road-"):
        bands = (row.view_bands if what.startswith("view:") else row.bands) or {}
        other = what.split("road-", 1)[1]
        road, b = bands.get("road"), bands.get(other)
        return math.nan if road is None or b is None else road - b
    v = {"online": row.online, "offline": row.offline, "views": row.views}[what]
    return math.nan if v is None else v


def _runs(results: Mapping[str, Result]) -> dict[str, AdaptRun]:
    """The stored records, typed."""
    return {k: AdaptRun.from_json(r) for k, r in results.items()}


FIGURES = (
    "online",
    "offline",
    "views",
    *(f"road-{b}" for b in CONTRASTS),
    *(f"view:road-{b}" for b in CONTRASTS),
)


def _arms(runs: Mapping[str, AdaptRun]) -> dict[str, str]:
    """{result key: its arm}: the method, and for ERU its λ and τ when the results hold ERU at
    more than one setting ("eru λ=0.001 τ=2")."""
    settings = {(r.eru.lam, r.eru.tau) for r in runs.values() if r.eru is not None}
    out = {}
    for k, r in runs.items():
        if r.method == "eru" and len(settings) > 1 and r.eru is not None:
            out[k] = f"eru λ={r.eru.lam:g} τ={r.eru.tau:g}"
        else:
            out[k] = r.method
    return out


def _order(arms: Sequence[str]) -> list[str]:
    """Arms in METHODS' order, ERU's settings by λ then τ."""

    def key(a: str) -> tuple[int, float, float]:
        base = a.split(" ")[0]
        if " " in a:
            lam, tau = (float(p.split("=")[1]) for p in a.split(" ")[1:])
            return (METHODS.index(base), lam, tau)
        return (METHODS.index(base), -1.0, -1.0)

    return sorted(set(arms), key=key)


def _label(arm: str) -> str:
    if " " in arm:
        return "ERU " + arm.split(" ", 1)[1].replace(" ", ", ")
    return LABELS[arm]


def paired(results: dict[str, Result], arm: str, other: str) -> dict[str, float]:
    """`arm` − `other` in held-out online Spearman after the last count, paired by env and data
    seed (the same Off model and stream): {"mean", "se", "n", "wins", "losses"}; n = 0 (mean
    and se nan) when no pair exists."""
    runs = _runs(results)
    arms = _arms(runs)
    last: dict[str, dict[tuple[str, int], float]] = {arm: {}, other: {}}
    for k, r in runs.items():
        if arms[k] in last and r.rows:
            last[arms[k]][(r.env, r.seed)] = _value(r.rows[-1], "online")
    d = np.array([v - last[other][p] for p, v in last[arm].items() if p in last[other]], np.float64)
    d = d[np.isfinite(d)]
    if not d.size:
        return {"mean": math.nan, "se": math.nan, "n": 0, "wins": 0, "losses": 0}
    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
    return {"mean": float(d.mean()), "se": se, "n": int(d.size),
            "wins": int((d > 0).sum()), "losses": int((d < 0).sum())}  # fmt: skip


def summarize(results: dict[str, Result]) -> dict[str, Any]:
    """{env: {arm: {"n": [...], "seeds": [...], <figure>: [[mean, sd, k], ...]}}} for every
    figure of `FIGURES` (the Spearmans and the road's contrasts with each band), over seeds;
    an arm is a method, or ERU at one (λ, τ) when the results hold several (`_arms`)."""
    typed = _runs(results)
    arms = _arms(typed)
    by: dict[tuple[str, str], list[AdaptRun]] = {}
    for k, r in typed.items():
        by.setdefault((r.env, arms[k]), []).append(r)
    out: dict[str, Any] = {}
    for (env, method), runs in sorted(by.items()):
        counts = [row.n for row in runs[0].rows]
        entry: dict[str, Any] = {"n": counts, "seeds": sorted(r.seed for r in runs)}
        for what in FIGURES:
            cells = []
            for i, _ in enumerate(counts):
                cell = summary([_value(r.rows[i], what) for r in runs if i < len(r.rows)])
                cells.append([cell["mean"], cell["std"], cell["n"]])
            entry[what] = cells
        out.setdefault(env, {})[method] = entry
    return out


def default_eru_arm(s: dict[str, Any]) -> str:
    """The arm of ERU at the loop's default λ and τ: "eru" when the results hold one setting,
    else its named arm ("eru λ=0.0001 τ=2", `_arms`)."""
    from arte.pipeline.config import ArteConfig

    ocl = ArteConfig().ocl
    named = f"eru λ={ocl.eru_lambda:g} τ={ocl.eru_tau:g}"
    return named if any(named in methods for methods in s.values()) else "eru"


def targets(s: dict[str, Any], method: str = "eru") -> dict[str, dict[str, float]]:
    """Per env, issue 29's figures of `method` against the reference and Off (the means over
    seeds): ratio to the reference's online Spearman after 100 and after 500 samples (or the
    counts nearest below), the gain over Off after the last count, and the forgetting (Off's
    offline Spearman minus the learner's after the last count)."""
    out: dict[str, dict[str, float]] = {}
    for env, methods in s.items():
        m, ref = methods.get(method), methods.get("reference")
        if m is None:
            continue
        counts = m["n"]

        def at(entry: dict[str, Any], n: int, what: str) -> float:
            ks = [i for i, c in enumerate(entry["n"]) if c <= n]
            return float(entry[what][ks[-1]][0]) if ks else math.nan

        row = {
            "gain_over_off": at(m, counts[-1], "online") - at(m, 0, "online"),
            "forgetting": at(m, 0, "offline") - at(m, counts[-1], "offline"),
        }
        for n in (100, 500):
            if ref is not None:
                r = at(ref, n, "online")
                row[f"ratio_{n}"] = at(m, n, "online") / r if r and math.isfinite(r) else math.nan
        out[env] = row
    return out


def _cell(c: Sequence[float]) -> str:
    mean, sd, k = c
    if not math.isfinite(mean):
        return "–"
    return (
        f"{mean:.2f}" + (f" ± {sd:.2f}" if math.isfinite(sd) else "") + (f" (n={k})" if k else "")
    )


_TABLES = (
    ("online", "online tour (adaptation): Spearman"),
    ("views", "online tour's far views (the place seen from 3-8 m): Spearman"),
    ("offline", "offline tour (forgetting): Spearman"),
)


def render(results: dict[str, Result], command: str = "", standing: Standing | None = None) -> str:
    """adaptation.md: per env, the held-out Spearman against n on the online tour, its far
    views and the offline tour, the road's contrast with the other bands, mean ± sd over the
    data seeds, and issue 29's target figures; then the requested runs without a result."""
    s = summarize(results)
    lines = [
        "# Adaptation: held-out Spearman after n online samples",
        "",
        f"`{command}`" if command else "",
        "",
        "Each learner is the loop's own (`Arte`, its replay between arrivals and the far views), "
        "started from seed s's Off model; it learns seed s's online tour in stream order, fed as "
        "the samples arrive driving, and is scored on seed s + 1's tours (places never seen): "
        "Spearman of the expected cost with C_r on the online tour (adaptation), on its far "
        "views and on the offline tour (forgetting); mean ± sd over data seeds. The reference is "
        "gradient boosting trained on the same first n online samples. The road's contrast is "
        "the median expected cost (class scale) of the held-out online samples on the road minus "
        'that in another band (bands by the true world position). docs/arte.md, "Adaptation".',
    ]
    for env, methods in s.items():
        counts = next(iter(methods.values()))["n"]
        for what, title in _TABLES:
            lines += ["", f"## {env}: {title}", ""]
            lines.append("| method | " + " | ".join(f"n={n}" for n in counts) + " |")
            lines.append("|---|" + "---|" * len(counts))
            for m in _order(list(methods)):
                if any(math.isfinite(c[0]) for c in methods[m][what]):
                    cells = " | ".join(_cell(c) for c in methods[m][what])
                    lines.append(f"| {_label(m)} | {cells} |")
        lines += ["", f"## {env}: the road's contrast with each band (samples / far views)", ""]
        lines.append("| method | band | " + " | ".join(f"n={n}" for n in counts) + " |")
        lines.append("|---|---|" + "---|" * len(counts))
        for m in _order(list(methods)):
            if m == "reference":
                continue
            for b in CONTRASTS:
                cells = " | ".join(
                    f"{_cell(a)} / {_cell(v).split(' (')[0]}"
                    for a, v in zip(methods[m][f"road-{b}"], methods[m][f"view:road-{b}"],
                                    strict=True)
                )  # fmt: skip
                lines.append(f"| {_label(m)} | road − {b.replace('_', ' ')} | {cells} |")
    eru_arms = _order([a for methods in s.values() for a in methods if a.startswith("eru ")])
    if eru_arms:
        lines += [
            "",
            "## ERU's λ and τ: held-out online Spearman after the last count, by setting",
            "",
            "Mean over the data seeds per env, then the mean over the envs (the selection "
            "score); ER and MIR beside it. The best score is bold.",
            "",
        ]
        envs = list(s)
        arms = [a for a in ("er", "mir") if any(a in s[e] for e in envs)] + eru_arms
        score = {}
        for a in arms:
            per = [s[e][a]["online"][-1][0] for e in envs if a in s[e]]
            score[a] = float(np.mean(per)) if per else math.nan
        best = max((a for a in arms if a.startswith("eru ")), key=lambda a: score[a])
        lines.append("| arm | " + " | ".join(envs) + " | score |")
        lines.append("|---|" + "---|" * (len(envs) + 1))
        for a in arms:
            cells = " | ".join(
                f"{s[e][a]['online'][-1][0]:.3f}" if a in s[e] else "–" for e in envs
            )
            sc = f"**{score[a]:.3f}**" if a == best else f"{score[a]:.3f}"
            lines.append(f"| {_label(a)} | {cells} | {sc} |")
        pairs = [(a, b) for a in ["eru", *eru_arms] for b in ("er", "mir")
                 if any(a in s[e] for e in envs) and any(b in s[e] for e in envs)]  # fmt: skip
        if pairs:
            lines += [
                "",
                "Paired by env and data seed (the same Off model and stream), held-out online "
                "Spearman after the last count; *beats* needs the mean above twice its standard "
                "error:",
                "",
                "| difference | mean ± standard error | pairs | higher / lower |",
                "|---|---|---|---|",
            ]
            for a, b in pairs:
                d = paired(results, a, b)
                if d["n"]:
                    lines.append(
                        f"| {_label(a)} − {_label(b)} | {d['mean']:+.3f} ± {d['se']:.3f} | "
                        f"{d['n']} | {d['wins']} / {d['losses']} |"
                    )
    arm = default_eru_arm(s)
    tg = targets(s, arm)
    if tg:
        lines += [
            "",
            "## Targets (issue 29): ARTE (ERU) against the reference and Off",
            "",
            ("" if arm == "eru" else f"ERU at the loop's default setting ({_label(arm)}). ")
            + "Ratio of ERU's held-out online Spearman to the reference's on the same samples "
            "(targets ≥ 0.8 after 100, ≥ 0.9 after 500), its gain over Off after the last count "
            "(env1: ≥ 0.2) and its forgetting (Off's offline Spearman minus ERU's: ≤ 0.1).",
            "",
            "| env | ratio after 100 | ratio after 500 | gain over Off | forgetting |",
            "|---|---|---|---|---|",
        ]
        for env, t in tg.items():
            lines.append(
                f"| {env} | {t.get('ratio_100', math.nan):.2f} | {t.get('ratio_500', math.nan):.2f}"
                f" | {t['gain_over_off']:+.2f} | {t['forgetting']:+.2f} |"
            )
    if standing is not None and standing.missing:
        lines += ["", *standing.missing_lines()]
    return "\n".join(lines) + "\n"


def figure(results: dict[str, Result], path: str | Path) -> Path | None:
    """adaptation.png: per env, held-out Spearman against n, online (solid) and offline
    (dashed), one colour per method."""
    if not results:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = summarize(results)
    envs = list(s)
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    colours = {"ft": "tab:orange", "er": "tab:green", "mir": "tab:purple", "eru": "tab:blue",
               "reference": "black"}  # fmt: skip
    for ax, env in zip(axes[0], envs, strict=True):
        for m in _order(list(s[env])):
            e = s[env][m]
            for cond, ls in (("online", "-"), ("offline", "--")):
                y = [c[0] for c in e[cond]]
                ax.plot(e["n"], y, ls, color=colours.get(m, "tab:gray"), marker="o", ms=3,
                        label=f"{_label(m)} {cond}")  # fmt: skip
        ax.set_title(env)
        ax.set_xlabel("online samples learned")
        ax.set_ylabel("held-out Spearman with C_r")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def write_report(
    results: dict[str, Result],
    out_dir: str | Path,
    command: str,
    standing: Standing | None = None,
) -> Path:
    """adaptation.md, adaptation.json and adaptation.png in `out_dir`; returns the Markdown.
    `standing` (default: these results, nothing failed) lists the runs without a result."""
    standing = standing or Standing(tuple(results), results, {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "adaptation.md"
    atomic_write_text(md, render(results, command, standing))
    doc = {"command": command, **standing.missing_doc(), "summary": summarize(results)}
    atomic_write_text(out / "adaptation.json", dumps(doc))
    figure(results, out / "adaptation.png")
    return md
