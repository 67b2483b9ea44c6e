"""What can be learned: a gradient-boosted reference on the cached samples of every
environment, condition and seed (`arte.runners.samples`), held out by seed.

Before tuning a learner, measure what the data allow: within each env x condition the reference
is trained on some seeds and tested on another (never at random among overlapping patches); the
shift is the reference trained on the offline condition and scored on the online one, against
one trained online.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_text
from arte.runners.samples import SampleSet
from arte.sweep.records import dumps, number


def _stack(sets: Sequence[SampleSet]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([s.patches for s in sets]), np.concatenate([s.costs for s in sets])


def learnability_table(
    sets: dict[tuple[str, str, int], SampleSet], test_seed: int, threads: int = 1
) -> list[dict[str, Any]]:
    """Per env: the reference held out by seed within each condition, and the shift.

    Rows: {"env", "condition", "spearman", "r2", "spearman_train", "n_train", "n_test"} for the
    within-condition figures, and {"env", "condition": "offline->online", ...} for the
    reference trained on the offline condition and scored on the online test seed; "shift" is
    the online reference's Spearman minus that one.
    """
    from threadpoolctl import threadpool_limits

    from arte.experiments.reference import fit_reference

    rows: list[dict[str, Any]] = []
    envs = sorted({k[0] for k in sets})
    with threadpool_limits(threads):
        for env in envs:
            within: dict[str, float] = {}
            for cond in ("offline", "online"):
                train = [
                    s
                    for (e, c, sd), s in sets.items()
                    if e == env and c == cond and sd != test_seed
                ]
                test = sets.get((env, cond, test_seed))
                if not train or test is None:
                    continue
                x, y = _stack(train)
                r = fit_reference(x, y, test.patches, test.costs)
                within[cond] = r.spearman
                rows.append({"env": env, "condition": cond, **r.to_json()})
            train_off = [
                s
                for (e, c, sd), s in sets.items()
                if e == env and c == "offline" and sd != test_seed
            ]
            test_on = sets.get((env, "online", test_seed))
            if train_off and test_on is not None:
                x, y = _stack(train_off)
                r = fit_reference(x, y, test_on.patches, test_on.costs)
                row = {"env": env, "condition": "offline->online", **r.to_json()}
                if "online" in within:
                    row["shift"] = within["online"] - r.spearman
                rows.append(row)
    return rows


def write_learnability(rows: list[dict[str, Any]], out_dir: str | Path, command: str) -> Path:
    """learnability.md and learnability.json in `out_dir`; returns the Markdown path."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# What can be learned: a gradient-boosted reference on the patches",
        "",
        f"`{command}`",
        "",
        "HistGradientBoostingRegressor on patch features (per wheel and channel mean, max, std "
        "and the raw patch), target the felt cost C_r; trained on the other seeds, tested on "
        "the test seed. `offline->online`: trained on the offline condition, scored online; "
        "shift = the online reference's Spearman minus that.",
        "",
        "| env | condition | Spearman (test) | R² (test) | Spearman (train) | n train | n test | shift / vs reference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        # the reference's records hold None where a score is NaN (the records codec)
        num = {
            k: number(r[k])
            for k in ("spearman", "r2", "spearman_train", "shift", "vs_reference")
            if k in r
        }
        extra = (
            f"{num['shift']:.2f}"
            if "shift" in num
            else (f"{num['vs_reference']:.2f} x" if "vs_reference" in num else "")
        )
        r2 = f"{num['r2']:.2f}" if np.isfinite(num["r2"]) else ""
        lines.append(
            f"| {r['env']} | {r['condition']} | {num['spearman']:.2f} | {r2} | "
            f"{num['spearman_train']:.2f} | {r['n_train']} | {r['n_test']} | {extra} |"
        )
    md = out / "learnability.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    atomic_write_text(out / "learnability.json", dumps({"command": command, "rows": rows}))
    return md


def off_fit(
    sets: dict[tuple[str, str, int], SampleSet],
    env: str,
    test_seed: int,
    config: Any = None,
) -> dict[str, float]:
    """The Off model held out within the offline condition: trained (bins and weights) on the
    other seeds' offline samples, Spearman of its expected cost with C_r on the test seed's, and
    on its own training data."""
    from arte.metrics.stats import spearman
    from arte.pipeline.arte import configure_threads
    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import make_model, predict_cost, train_offline
    from arte.supervision.generator import Sample

    cfg = config or ArteConfig()
    configure_threads(cfg)
    train = [s for (e, c, sd), s in sets.items() if e == env and c == "offline" and sd != test_seed]
    test = sets.get((env, "offline", test_seed))
    if not train or test is None:
        raise InputError(
            f"need offline samples of {env} for seeds other than and equal to {test_seed}"
        )
    x, y = _stack(train)
    samples = [Sample(p, float(c), 0.0, 0.0, 0.0, 0.0, 1.0, 1.0) for p, c in zip(x, y, strict=True)]
    off = train_offline(samples, cfg)
    model = make_model(cfg)
    model.load_state_dict(off.model_state)
    model.eval()
    return {
        "spearman": spearman(predict_cost(model, off.bins, test.patches), test.costs),
        "spearman_train": spearman(predict_cost(model, off.bins, x), y),
        "final_loss": float(off.losses[-1]),
    }
