"""What can be learned: a gradient-boosted reference on the cached samples of every
environment, condition and seed (`arte.runners.samples`), held out by seed.

Before tuning a learner, measure what the data allow: within each env x condition the reference
is trained on some seeds and tested on another (never at random among overlapping patches); the
shift is the reference trained on the offline condition and scored on the online one, against
one trained online.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_text
from arte.experiments.reference import ReferenceResult
from arte.runners.samples import SampleSet
from arte.sweep.records import Record, codec, dumps

if TYPE_CHECKING:
    from arte.pipeline.config import ArteConfig


@dataclass(frozen=True, slots=True)
class LearnabilityRow(Record):
    """A row of the report: a model's fit (`reference`: the reference's figures, or the Off
    model's with R² NaN) in `env` and `condition` ("offline", "online", "offline->online",
    "Off model (offline)"); `shift`: the online reference's Spearman minus the
    offline->online one's; `final_loss` and `vs_reference` (its Spearman over the
    reference's): the Off model's. Written as one object (`reference` inline)."""

    env: str
    condition: str
    reference: ReferenceResult = field(metadata=codec(inline=True))
    shift: float | None = field(default=None, metadata=codec(omit_none=True))
    final_loss: float | None = field(default=None, metadata=codec(omit_none=True))
    vs_reference: float | None = field(default=None, metadata=codec(omit_none=True))


def _stack(sets: Sequence[SampleSet]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([s.patches for s in sets]), np.concatenate([s.costs for s in sets])


def learnability_table(
    sets: dict[tuple[str, str, int], SampleSet], test_seed: int, threads: int = 1
) -> list[LearnabilityRow]:
    """Per env: the reference held out by seed within each condition, and the shift.

    Rows: the within-condition figures of each condition, and ("offline->online") the
    reference trained on the offline condition and scored on the online test seed, with its
    shift (the online reference's Spearman minus that one).
    """
    from threadpoolctl import threadpool_limits

    from arte.experiments.reference import fit_reference

    rows: list[LearnabilityRow] = []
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
                rows.append(LearnabilityRow(env, cond, r))
            train_off = [
                s
                for (e, c, sd), s in sets.items()
                if e == env and c == "offline" and sd != test_seed
            ]
            test_on = sets.get((env, "online", test_seed))
            if train_off and test_on is not None:
                x, y = _stack(train_off)
                r = fit_reference(x, y, test_on.patches, test_on.costs)
                shift = within["online"] - r.spearman if "online" in within else None
                rows.append(LearnabilityRow(env, "offline->online", r, shift))
    return rows


def write_learnability(rows: Sequence[LearnabilityRow], out_dir: str | Path, command: str) -> Path:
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
    for row in rows:
        r = row.reference
        extra = (
            f"{row.shift:.2f}"
            if row.shift is not None
            else (f"{row.vs_reference:.2f} x" if row.vs_reference is not None else "")
        )
        r2 = f"{r.r2:.2f}" if np.isfinite(r.r2) else ""
        lines.append(
            f"| {row.env} | {row.condition} | {r.spearman:.2f} | {r2} | "
            f"{r.spearman_train:.2f} | {r.n_train} | {r.n_test} | {extra} |"
        )
    md = out / "learnability.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    doc = {"command": command, "rows": [row.to_json() for row in rows]}
    atomic_write_text(out / "learnability.json", dumps(doc))
    return md


def off_fit(
    sets: dict[tuple[str, str, int], SampleSet],
    env: str,
    test_seed: int,
    config: ArteConfig | None = None,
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
