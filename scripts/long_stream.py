"""The loop's learner over a long stream: does it keep what 500 samples gave it? (issue 30)

Streams three design seeds' online tours twice (3000 samples, `replay_stream`: the loop's
batches and its replay between arrivals) through `Arte` from the Off model of the first, and
scores it on a fourth seed's online tour after every 500: held-out Spearman, the spread of the
expected cost, ‖θ‖², finiteness. Design seeds only (0-4).

    python scripts/long_stream.py env1 lr=1e-3 lr=3e-4 'lr=1e-3,lam=1e-2' 'method=er,mirror=0'

Each argument after the env is one setting of the loop's learner, `key=value` pairs joined by
commas: lr (Adam's rate), lam and tau (ERU's λ and τ), method (er, mir, eru), mirror (1 / 0:
`OCLConfig.mirror` and `OfflineConfig.mirror` both), tests (the held-out seeds, joined by +;
default 1+2+3+4). An unset key keeps `ArteConfig`'s default. It prints one line per (test seed,
setting, count) and, last, the means over the test seeds.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import torch

from arte.metrics.stats import spearman
from arte.pipeline import Arte
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import class_probabilities
from arte.runners.samples import cached_offline_model, collect_sets, replay_stream

DESIGN = (0, 1, 2, 3, 4)


def config(st: dict[str, str], seed: int) -> ArteConfig:
    """`ArteConfig` with the setting's keys applied (the module docstring)."""
    cfg = ArteConfig(method=st.get("method", "eru"), seed=seed)
    ocl, offline = cfg.ocl, cfg.offline
    if "lr" in st:
        ocl = replace(ocl, lr=float(st["lr"]))
    if "lam" in st:
        ocl = replace(ocl, eru_lambda=float(st["lam"]))
    if "tau" in st:
        ocl = replace(ocl, eru_tau=float(st["tau"]))
    if "mirror" in st:
        ocl = replace(ocl, mirror=st["mirror"] == "1")
        offline = replace(offline, mirror=st["mirror"] == "1")
    return replace(cfg, ocl=ocl, offline=offline)


def run(env: str, st: dict[str, str], test_seed: int) -> list[tuple[int, float, float, float]]:
    train = [s for s in DESIGN if s != test_seed][:3]
    cfg = config(st, train[0])
    off = cached_offline_model(env, train[0], cfg, cache_dir="runs/cache")
    sets = collect_sets([env], ["online"], [*train, test_seed], 500, "runs/cache")
    test = sets[(env, "online", test_seed)]
    arte = Arte(cfg, off)
    rows = []
    try:
        for k, s in enumerate(train + train):
            replay_stream(arte, sets[(env, "online", s)].to_samples())
            p = class_probabilities(arte.model, test.patches.astype(np.float32))
            if not np.isfinite(p).all():
                raise SystemExit(f"{env} {st} test {test_seed}: non-finite predictions")
            cost = off.bins.expected_cost(p)
            norm = sum(float(q.detach().square().sum()) for q in arte.model.parameters())
            rows.append(((k + 1) * 500, spearman(cost, test.costs), float(cost.std()), norm))
    finally:
        arte.close()
    return rows


def main(env: str, *settings: str) -> None:
    torch.set_num_threads(1)
    for arg in settings or ("lr=1e-3", "lr=3e-4"):
        st = dict(kv.split("=", 1) for kv in arg.split(","))
        per = []
        for t in (int(s) for s in st.get("tests", "1+2+3+4").split("+")):
            rows = run(env, st, t)
            per.append(rows)
            for n, rho, spread, norm in rows:
                print(f"{env} {arg} test {t} n {n}: held-out {rho:.2f}, spread {spread:.3f}, "
                      f"|theta|^2 {norm:.0f}", flush=True)  # fmt: skip
        mean = np.mean([[r[1] for r in rows] for rows in per], axis=0)
        norms = np.mean([[r[3] for r in rows] for rows in per], axis=0)
        counts = [r[0] for r in per[0]]
        print(f"{env} {arg} mean over tests: " + ", ".join(
            f"n {n}: {m:.2f} (|theta|^2 {w:.0f})" for n, m, w in zip(counts, mean, norms, strict=True)
        ), flush=True)  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])
