"""Tiny synthetic sample sets in the terrain cache's format, for the studies on the terrain
stream (terrain_ocl, eru_search)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arte.experiments.terrain_ocl import TASKS
from arte.runners.samples import cache_path

N = 60  # samples per synthetic set


def _write_cache(root: Path, n: int = N, data_seeds: int = 3, samples: int = 500) -> Path:
    """Six tasks × `data_seeds` sets of `n` samples named as the cache names them. Along a
    straight route (0.25 m steps); the cost is a task-dependent function of the patch mean."""
    root.mkdir(parents=True, exist_ok=True)
    for t, (env, cond) in enumerate(TASKS):
        for seed in range(data_seeds):
            rng = np.random.default_rng([t, seed])
            patches = rng.random((n, 3, 10, 10)).astype(np.float32)
            costs = 1.0 + (1 + t) * patches.mean(axis=(1, 2, 3)) + 0.1 * rng.random(n)
            xy = np.stack([0.25 * np.arange(n) + 100.0 * t, np.zeros(n)], axis=1)
            np.savez_compressed(
                cache_path(root, env, cond, seed, samples), patches=patches, costs=costs, xy=xy
            )
    return root
