"""Hyperparameter choice on the first two tasks only (Mai et al.'s protocol).

Stage 1 picks the learning rate of ER and of MIR from `LR_GRID`; stage 2 picks ERU's λ and τ
from `LAMBDA_GRID` × `TAU_GRID` at MIR's learning rate (ERU is MIR plus its loss term). Every
candidate runs on tasks 0 and 1 of all three corruptions at memory 100, seed 0; the score is
the final accuracy over the two tasks' test sets averaged over the corruptions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from arte.experiments.ocl.corruption import CORRUPTIONS
from arte.experiments.ocl.records import OclRun
from arte.experiments.ocl.spec import RunSpec
from arte.sweep.records import JsonObject

LR_GRID = (0.03, 0.1, 0.3)
LAMBDA_GRID = (1e-5, 1e-4, 1e-3, 1e-2)
TAU_GRID = (0.5, 2.0)


def lr_specs(dataset: str = "mnist5k", memory: int = 100, seed: int = 0) -> list[RunSpec]:
    """Stage 1: ER and MIR at every learning rate of `LR_GRID`, first two tasks."""
    return [
        RunSpec(dataset, c, memory, m, seed, lr=lr, max_tasks=2)
        for m in ("er", "mir")
        for lr in LR_GRID
        for c in CORRUPTIONS
    ]


def eru_specs(
    lr: float, dataset: str = "mnist5k", memory: int = 100, seed: int = 0
) -> list[RunSpec]:
    """Stage 2: ERU at every (λ, τ) of the grids, at learning rate `lr`, first two tasks."""
    return [
        RunSpec(dataset, c, memory, "eru", seed, lr=lr, eru_lambda=lam, eru_tau=tau, max_tasks=2)
        for lam in LAMBDA_GRID
        for tau in TAU_GRID
        for c in CORRUPTIONS
    ]


def scores(
    specs: Sequence[RunSpec], results: Mapping[str, JsonObject]
) -> dict[tuple[str, float, float, float], float]:
    """Mean final accuracy over corruptions per (method, lr, λ, τ) (λ = τ = 0 for ER/MIR) of
    the stored runs (`OclRun`s)."""
    groups: dict[tuple[str, float, float, float], list[float]] = {}
    for s in specs:
        if s.key() not in results:
            continue
        lam, tau = (s.eru_lambda, s.eru_tau) if s.method == "eru" else (0.0, 0.0)
        run = OclRun.from_json(results[s.key()])
        groups.setdefault((s.method, s.lr, lam, tau), []).append(run.final_accuracy)
    return {k: float(np.mean(v)) for k, v in groups.items()}


def best(score: dict[tuple[str, float, float, float], float], method: str) -> tuple[float, ...]:
    """(lr, λ, τ) of the best-scoring candidate of `method`."""
    cands = {k: v for k, v in score.items() if k[0] == method}
    key = max(cands, key=lambda k: cands[k])
    return key[1:]
