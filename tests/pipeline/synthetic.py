"""Synthetic terrain types for pipeline tests: C_n patches of a few kinds and a known C_r."""

from __future__ import annotations

import numpy as np

from arte.supervision import Sample

# Mean (height, slope, roughness) of the C_n patches of each terrain type.
TYPES = {
    "gravel": (0.05, 0.1, 0.6),
    "grass": (0.3, 0.05, 0.2),
    "slope": (0.1, 0.7, 0.1),
    "rocks": (0.7, 0.4, 0.8),
    "puddle": (0.05, 0.1, 0.28),  # looks like gravel, a little smoother: feels very different
}
BEFORE = {"gravel": 0.4, "grass": 0.2, "slope": 0.6, "rocks": 1.0, "puddle": 0.1}  # C_r offline
AFTER = {"gravel": 0.9, "grass": 0.05, "slope": 0.6, "rocks": 1.0, "puddle": 0.1}  # after the shift


def samples(kind: str, n: int, costs: dict[str, float], rng: np.random.Generator) -> list[Sample]:
    mean = np.asarray(TYPES[kind], np.float32)[:, None, None]
    out = []
    for _ in range(n):
        patch = np.clip(mean + rng.normal(0, 0.05, (3, 10, 10)), 0, 1).astype(np.float32)
        cost = costs[kind] + float(rng.normal(0, 0.02))
        out.append(Sample(patch, cost, 0.0, 0.0, 0.0, 0.0, 0.8, 1.0))
    return out


def mixed(
    kinds: list[str], n: int, costs: dict[str, float], rng: np.random.Generator
) -> list[Sample]:
    out = []
    for k in kinds:
        out += samples(k, n, costs, rng)
    order = rng.permutation(len(out))
    return [out[i] for i in order]
