"""Issue 30's Table II targets, per env, from a Table II folder's run records.

    .venv/bin/python scripts/table2_targets.py results/table2 [suffix]

`suffix` selects the runs by the end of their key (e.g. `-prior-tour`; default: the runs with
no suffix). Prints a markdown table: ARTE − Off on PMI-abs-Top5% z (paired by trial, mean ±
standard error), ARTE's share of the Oracle's gain over Off, how often ARTE drove the Oracle's
band, the planner costmaps' Spearman against the probe (ARTE, Oracle, Off), Offline Oracle −
Oracle, and the runs that reached the goal.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from statistics import mean, stdev

METHODS = ("mean", "off", "ft", "er", "mir", "eru", "offline-oracle", "oracle")


def load(folder: Path, suffix: str) -> dict[tuple[str, str, int], dict]:
    runs = {}
    pat = re.compile(rf"^(env\d)-({'|'.join(METHODS)})-t(\d+){re.escape(suffix)}\.json$")
    for f in sorted((folder / "runs").glob("*.json")):
        m = pat.match(f.name)
        if m:
            d = json.loads(f.read_text())
            runs[(m[1], m[2], int(m[3]))] = d.get("result", d)
    return runs


def z(r: dict) -> float:
    return float(r["pmi"]["top5"]["z"])


def paired(runs: dict, env: str, a: str, b: str, trials: list[int]) -> tuple[float, float, int]:
    d = [z(runs[(env, a, t)]) - z(runs[(env, b, t)]) for t in trials
         if (env, a, t) in runs and (env, b, t) in runs]  # fmt: skip
    if len(d) < 2:
        return math.nan, math.nan, len(d)
    return mean(d), stdev(d) / math.sqrt(len(d)), len(d)


def spearman(r: dict) -> float:
    return float(r["costmap"]["planner"]["spearman"]["estimate"])


def main(folder: str, suffix: str = "") -> None:
    runs = load(Path(folder), suffix)
    envs = sorted({e for e, _, _ in runs})
    trials = sorted({t for _, _, t in runs})
    print(f"{len(runs)} runs, trials {trials}\n")
    print("| target | " + " | ".join(envs) + " |")
    print("|---|" + "---|" * len(envs))
    rows: dict[str, list[str]] = {k: [] for k in (
        "ARTE − Off (top5 z, paired, mean ± SE)", "ARTE − Off > 2 SE below 0",
        "ARTE's share of the Oracle's gain over Off", "ARTE drives the Oracle's band",
        "planner Spearman ARTE / Oracle / Off", "Offline Oracle − Oracle (mean ± SE)",
        "routes: ARTE / Off / Oracle / Offline Oracle", "reached the goal",
    )}  # fmt: skip
    for env in envs:
        d, se, n = paired(runs, env, "eru", "off", trials)
        rows["ARTE − Off (top5 z, paired, mean ± SE)"].append(f"{d:+.2f} ± {se:.2f} (n {n})")
        rows["ARTE − Off > 2 SE below 0"].append("met" if d < -2 * se else "**miss**")
        g, _, _ = paired(runs, env, "off", "oracle", trials)
        rows["ARTE's share of the Oracle's gain over Off"].append(
            f"{-d / g:.2f} of {g:+.2f}" if g > 0 else f"gain {g:+.2f}: undefined"
        )
        same = sum(
            runs[(env, "eru", t)]["route"]["band"] == runs[(env, "oracle", t)]["route"]["band"]
            for t in trials if (env, "eru", t) in runs and (env, "oracle", t) in runs
        )  # fmt: skip
        rows["ARTE drives the Oracle's band"].append(f"{same} of {len(trials)}")
        sp = []
        for m in ("eru", "oracle", "off"):
            vals = [spearman(runs[(env, m, t)]) for t in trials if (env, m, t) in runs]
            sp.append(mean(vals) if vals else math.nan)
        rows["planner Spearman ARTE / Oracle / Off"].append(
            f"{sp[0]:.2f} / {sp[1]:.2f} / {sp[2]:.2f} ({sp[0] / sp[1]:.2f} ×)"
        )
        w, wse, _ = paired(runs, env, "offline-oracle", "oracle", trials)
        rows["Offline Oracle − Oracle (mean ± SE)"].append(f"{w:+.2f} ± {wse:.2f}")
        routes = []
        for m in ("eru", "off", "oracle", "offline-oracle"):
            bands = [runs[(env, m, t)]["route"]["band"] for t in trials if (env, m, t) in runs]
            road = sum(b == "road" for b in bands)
            routes.append(f"road {road}/{len(bands)}")
        rows["routes: ARTE / Off / Oracle / Offline Oracle"].append(", ".join(routes))
        ok = [r["success"] for (e, _, _), r in runs.items() if e == env]
        bad = [f"{m} t{t} {r['reason']}" for (e, m, t), r in runs.items()
               if e == env and not r["success"]]  # fmt: skip
        rows["reached the goal"].append(
            f"{sum(ok)} of {len(ok)}" + (f" ({', '.join(bad)})" if bad else "")
        )
    for k, v in rows.items():
        print(f"| {k} | " + " | ".join(v) + " |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "")
