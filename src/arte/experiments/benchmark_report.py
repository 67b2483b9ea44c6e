"""benchmark.md, benchmark.json and benchmark.png of `arte sim benchmark` (`experiments.benchmark`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write, atomic_write_text
from arte.experiments.benchmark import BANDS, TARGETS
from arte.sweep.records import dumps


def _f(v: Any, fmt: str = ".2f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "–"


def _mark(ok: bool | None) -> str:
    return "–" if ok is None else ("pass" if ok else "**FAIL**")


def _summary(result: dict[str, Any]) -> list[str]:
    envs = list(result["envs"])
    names = list(next(iter(result["envs"].values()))["checks"]) if envs else []
    lines = ["| target | " + " | ".join(envs) + " |", "|---|" + "---|" * len(envs)]
    for n in names:
        lines.append(
            f"| {n} | " + " | ".join(_mark(result["envs"][e]["checks"][n]) for e in envs) + " |"
        )
    return lines


def _felt(result: dict[str, Any]) -> list[str]:
    lines = [
        "| env | condition | "
        + " | ".join(f"{b} C_r" for b in BANDS)
        + " | order (cheapest first) | best route by the rule (seeds) |",
        "|---|---|" + "---|" * len(BANDS) + "---|---|",
    ]
    for env, e in result["envs"].items():
        for cond in ("offline", "online"):
            f = e["felt"][cond]
            cells = [
                f"{_f(f['median'][b])} [{_f(f['iqr'][b][0])}, {_f(f['iqr'][b][1])}]"
                + (f" ({f['inf'][b]} not crossed)" if f["inf"][b] else "")
                for b in BANDS
            ]
            best = [r[cond]["best"] for r in e["routes"]]
            counts = ", ".join(f"{b} {best.count(b)}" for b in BANDS if best.count(b))
            lines.append(
                f"| {env} | {cond} | "
                + " | ".join(cells)
                + f" | {' < '.join(f['order'])} | {counts} |"
            )
    return lines


def _routes(result: dict[str, Any]) -> list[str]:
    lines = [
        "| env | seed | offline levels (d / n / s) | online levels | offline best | online best | online cost of the offline best |",
        "|---|---|---|---|---|---|---|",
    ]
    for env, e in result["envs"].items():
        for r in e["routes"]:
            lv = {
                c: " / ".join(_f(r[c]["levels"][b]) for b in BANDS) for c in ("offline", "online")
            }
            lines.append(
                f"| {env} | {r['seed']} | {lv['offline']} | {lv['online']} | {r['offline']['best']} | "
                f"{r['online']['best']} | {_f(100 * r['loss'], '+.0f')} % |"
            )
    return lines


def _drives(result: dict[str, Any]) -> list[str]:
    lines = [
        "| env | seed | Offline Oracle route | z | Oracle route | z | Offline Oracle − Oracle |",
        "|---|---|---|---|---|---|---|",
    ]
    any_drive = False
    for env, e in result["envs"].items():
        for seed, d in sorted(e.get("drives", {}).items()):
            any_drive = True
            oo, o = d.get("offline-oracle", {}), d.get("oracle", {})
            diff = oo.get("z", math.nan) - o.get("z", math.nan)
            fail = (
                ""
                if oo.get("success", True) and o.get("success", True)
                else " (a drive failed: "
                + ", ".join(x["reason"] for x in (oo, o) if x and not x.get("success", True))
                + ")"
            )
            lines.append(
                f"| {env} | {seed} | {oo.get('route', '–')} | {_f(oo.get('z'), '.1f')} | "
                f"{o.get('route', '–')} | {_f(o.get('z'), '.1f')} | {_f(diff, '+.1f')}{fail} |"
            )
        g = e.get("gain")
        if g:
            lines.append(
                f"| {env} | **mean** | | | | | **{_f(g['mean'], '+.1f')} ± {_f(g['se'], '.1f')}** "
                f"(n {g['n']}; routes differ {g['routes_differ']}) |"
            )
    return lines if any_drive else ["No drives in this run (`--drives` off)."]


def _learnable(result: dict[str, Any]) -> list[str]:
    lines = [
        "| env | condition | AUC road vs north (least seed) | AUC road vs south (least seed) | order hits | reference Spearman mean [min, max] |",
        "|---|---|---|---|---|---|",
    ]
    for env, e in result["envs"].items():
        for cond in ("offline", "online"):
            sep = e["separability"][cond]
            hits = sum(r["hit"] for r in e["order"][cond])
            sp = [v for v in e["spearman"][cond].values() if math.isfinite(v)]
            spt = f"{np.mean(sp):.2f} [{min(sp):.2f}, {max(sp):.2f}]" if sp else "–"
            lines.append(
                f"| {env} | {cond} | {_f(sep['north']['auc'])} ({_f(sep['north']['min'])}) | "
                f"{_f(sep['south']['auc'])} ({_f(sep['south']['min'])}) | "
                f"{hits} / {len(e['order'][cond])} | {spt} |"
            )
    return lines


def _orders(result: dict[str, Any]) -> list[str]:
    lines = ["| env | condition | train → test | predicted band medians (d / n / s) | order | true order |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for env, e in result["envs"].items():
        for cond in ("offline", "online"):
            true = " < ".join(e["felt"][cond]["order"])
            for r in e["order"][cond]:
                med = " / ".join(_f(r["medians"][b]) for b in BANDS)
                mark = "" if r["hit"] else " ✗"
                lines.append(f"| {env} | {cond} | {r['train']} → {r['test']} | {med} | "
                             f"{' < '.join(r['order']) or '–'}{mark} | {true} |")  # fmt: skip
    return lines


def _tours(result: dict[str, Any]) -> list[str]:
    lines = []
    for env, e in result["envs"].items():
        short = [s for s in e["sets"] if s.get("missing")]
        rec = sum(int(s.get("recoveries", 0)) for s in e["sets"])
        lines.append(
            f"- {env}: sample sets {len(e['sets']) - len(short)} of {len(e['sets'])} drove every "
            f"band ({rec} back-ups in all)"
            + (
                "; short: "
                + "; ".join(
                    f"{s['condition']} seed {s['seed']}: "
                    + ", ".join(f"{b} ({w})" for b, w in s["missing"].items())
                    for s in short
                )
                if short
                else ""
            )
        )
        tours = e.get("tours", [])
        if tours:
            bad = [t for t in tours if not t["complete"]]
            seeds = sorted({t["seed"] for t in tours})
            lines.append(
                f"  - tour driven without collecting on seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} seeds × 2 "
                f"conditions): {len(tours) - len(bad)} of {len(tours)} drove every band"
                + (
                    "; short: "
                    + "; ".join(
                        f"{t['condition']} seed {t['seed']} ({t['end']} at {t['at']}, coverage "
                        + ", ".join(f"{b} {v:.2f}" for b, v in t["coverage"].items())
                        + ")"
                        for t in bad
                    )
                    if bad
                    else ""
                )
            )
    return lines


def figure(result: dict[str, Any], path: Path) -> None:
    """benchmark.png: each env's band felt cost (median, IQR) offline and online."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(result["envs"])
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        e = result["envs"][env]
        x = np.arange(len(BANDS))
        for k, (cond, color) in enumerate((("offline", "#7a9cc6"), ("online", "#d98b5f"))):
            f = e["felt"][cond]
            med = np.array([f["median"][b] for b in BANDS], float)
            lo = med - np.array([f["iqr"][b][0] for b in BANDS], float)
            hi = np.array([f["iqr"][b][1] for b in BANDS], float) - med
            ax.bar(
                x + (k - 0.5) * 0.38, med, 0.36, yerr=[lo, hi], color=color, label=cond, capsize=3
            )
        ax.set_xticks(x, ["road", "north", "south"])
        ax.set_title(env)
        ax.set_ylabel("felt C_r (probe median, IQR)")
        ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)


def write_benchmark(result: dict[str, Any], out_dir: str | Path, command: str) -> Path:
    """benchmark.md, benchmark.json and benchmark.png in `out_dir`; returns the Markdown path."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    seeds = result["seeds"]
    lines = [
        "# The benchmark's own check: can adapting win, and can C_n tell the bands apart?",
        "",
        f"`{command}`",
        "",
        f"Seeds {', '.join(map(str, seeds))}; {result['samples']} samples a tour; "
        f"{result['per_band']} probes a band and seed; the planner's weight w = {result['weight']:g}. "
        "The simulator's truth and the gradient-boosted reference only: no learner of the loop. "
        "Targets (issue 30): Offline Oracle − Oracle on PMI-abs-Top5% z > "
        f"{TARGETS['gain_se']:g} SE and routes that differ in ≥ 4 of 5 trials; road against each "
        f"detour AUC ≥ {TARGETS['auc']}; the band order learnable in ≥ 4 of 5 held-out seeds; "
        f"reference Spearman ≥ {TARGETS['spearman']}; every tour drives every band.",
        "",
        "## Targets",
        "",
        *_summary(result),
        "",
        "![band felt costs](benchmark.png)",
        "",
        "## Each band's felt cost (probe medians over the seeds, IQR)",
        "",
        *_felt(result),
        "",
        "## The planner's rule on the true band costs, per seed",
        "",
        "Levels: each band's median felt cost on the seed's C_r bins (equal-frequency over its "
        "offline tour, class / (K − 1)); a route costs L (1 + w c). The last column: what the "
        "route that is best offline costs online, over the online best.",
        "",
        *_routes(result),
        "",
        "## The Oracles' drives (Table II's runs)",
        "",
        *_drives(result),
        "",
        "## What can be told apart and learned (held out by seed)",
        "",
        "AUC: a gradient-boosted classifier on the reference's patch features, trained on the "
        "other seeds' samples of the two bands, pooled over the held-out seeds (the least "
        "seed's in brackets). Order hits: the reference trained on one seed's 500 samples ranks "
        "the bands on the next seed's samples in the true order. Spearman: the reference trained "
        "on every other seed.",
        "",
        *_learnable(result),
        "",
        "### Each held-out band order",
        "",
        *_orders(result),
        "",
        "## The tours",
        "",
        *_tours(result),
        "",
    ]
    md = out / "benchmark.md"
    figure(result, out / "benchmark.png")
    atomic_write_text(out / "benchmark.json", dumps({"command": command, **result}))
    atomic_write_text(md, "\n".join(lines))
    return md


__all__ = ["figure", "write_benchmark"]
