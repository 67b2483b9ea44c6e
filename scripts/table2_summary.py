"""A compact Table II (as the README and docs/results.md show it): a few rows of results/table2/table2.json per env.

    .venv/bin/python scripts/table2_summary.py results/table2/table2.json
"""

from __future__ import annotations

import json
import math
import sys

ROWS = (
    ("table2", "PMI-Max z", "PMI-Max z", ".1f"),
    ("table2", "PMI-abs-Top5% z", "PMI-abs-Top5% z", ".1f"),
    ("table2", "PMI-abs-Top5% roll", "PMI-abs-Top5% roll", ".2f"),
    ("navigation", "success (runs that reached the goal)", "reached the goal", ".2f"),
    ("costmap", "final", "final costmap Spearman vs probe [95 % CI]", ".2f"),
    ("costmap", "planner", "planner costmap Spearman vs probe [95 % CI]", ".2f"),
)


def cell(v: dict[str, object] | None, fmt: str) -> str:
    if not v or v.get("mean") is None or not math.isfinite(float(v["mean"])):  # type: ignore[arg-type]
        return "—"
    std = v.get("std")
    s = format(float(v["mean"]), fmt)  # type: ignore[arg-type]
    return s + (f" ({format(float(std), fmt)})" if std is not None else "")  # type: ignore[arg-type]


IDS = {
    "Mean": "mean", "Off": "off", "FT": "ft", "ER": "er", "MIR": "mir", "ARTE": "eru",
    "Oracle": "oracle", "Offline Oracle": "offline-oracle",
}  # fmt: skip


def interval(v: dict[str, dict[str, dict[str, float]]] | None, fmt: str, which: str) -> str:
    """The pooled costmap's (`which`: final or planner) Spearman and its 95 % interval."""
    if not v or which not in v or v[which]["spearman"]["estimate"] is None:
        return "—"
    sp = v[which]["spearman"]
    return f"{sp['estimate']:{fmt}} [{sp['low']:{fmt}}, {sp['high']:{fmt}}]"


def main(path: str) -> None:
    d = json.load(open(path, encoding="utf-8"))
    envs = list(d["table2"])
    methods = list(next(iter(d["table2"][envs[0]].values())))
    print("| env | metric | " + " | ".join(methods) + " |")
    print("|---|---|" + "---|" * len(methods))
    for env in envs:
        for section, key, name, fmt in ROWS:
            if section == "costmap":
                pooled = d["costmap"]["pooled"]
                cells = [interval(pooled.get(f"{env}/{IDS[m]}"), fmt, key) for m in methods]
            else:
                row = d[section].get(env, {}).get(key) or {}
                cells = [cell(row.get(m), fmt) for m in methods]
            print(f"| {env} | {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/table2/table2.json")
