"""Costmap readouts compared on held-out samples (issue 29): does another readout of Π_θ's
class probabilities keep more of the contrast between env1's road and the bands beside it?

For data seeds s (Off on offline s; ERU after the online tour s, fed as it arrives driving),
scored on seed s + 1's online tour: per readout, the Spearman with C_r, the median of each route
band (by the sample's true world position: scoring only) and the ratio of the planner's
functional (1 + w·c) between the road and the cheaper strip beside it (w = 10).

- expected: E[k] / (K - 1), the costmap's;
- median: the median of the class distribution with each class spread uniformly over
  [k - 1/2, k + 1/2], / (K - 1), clipped to [0, 1] (`supervision.cost.median_level`);
- sharp2: E[k] / (K - 1) under p² renormalised;
- felt: E[C_r] with each class at the mean felt cost of the samples the model learned in it,
  (E - q05) / (2 (q95 - q05)) clipped to [0, 1], q the offline tour's cost percentiles.

    python scripts/readouts.py env1 0,1,2,3
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import torch

from arte.experiments.adaptation.run import BANDS, _band_of
from arte.metrics.stats import spearman
from arte.pipeline.arte import Arte
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import class_probabilities, train_offline
from arte.runners.samples import collect_sets, replay_stream

W = 10.0


def readouts(p: np.ndarray, mu: np.ndarray, lo: float, hi: float) -> dict[str, np.ndarray]:
    from arte.supervision.cost import median_level

    k = p.shape[1]
    lv = np.arange(k) / (k - 1)
    q = p**2
    q /= q.sum(1, keepdims=True)
    return {
        "expected": p @ lv,
        "median": median_level(p, axis=1),
        "sharp2": q @ lv,
        "felt": np.clip((p @ mu - lo) / (2 * (hi - lo)), 0, 1),
    }


def main(env: str, seeds: list[int]) -> None:
    torch.set_num_threads(1)
    names = [b[0] for b in BANDS]
    print(f"# {env}: readouts on held-out samples (train s, test s + 1)\n")
    print("| seed | model | readout | Spearman | MAE | " + " | ".join(names) + " | road / strip ratio |")
    print("|---|---|---|---|---|" + "---|" * len(names) + "---|")
    for seed in seeds:
        sets = collect_sets([env], ["offline", "online"], [seed, seed + 1], 500, "runs/cache")
        offs, ons = sets[(env, "offline", seed)], sets[(env, "online", seed)]
        test = sets[(env, "online", seed + 1)]
        cfg = ArteConfig(seed=seed)
        off = train_offline(offs.to_samples(), dataclasses.replace(cfg, method="off"))
        band = _band_of(env, seed + 1, test.xy)
        lo, hi = np.percentile(offs.costs, [5, 95])
        for method in ("off", "eru"):
            arte = Arte(dataclasses.replace(cfg, method=method), off)
            seen = offs.costs
            if method == "eru":
                replay_stream(arte, ons.to_samples())
                seen = np.concatenate([offs.costs, ons.costs])
            cls = off.bins.classify(seen)
            mu = np.array([seen[cls == k].mean() if (cls == k).any() else np.nan for k in range(10)])
            mu = np.where(np.isfinite(mu), mu, np.nanmax(mu))
            assert arte.model is not None
            p = class_probabilities(arte.model, test.patches.astype(np.float32))
            for name, v in readouts(p, mu, lo, hi).items():
                med = {n: float(np.median(v[band == i])) for i, n in enumerate(names)}
                strip = min(med["beside_north"], med["beside_south"])
                ratio = (1 + W * med["road"]) / (1 + W * strip)
                mae = float(np.mean(np.abs(v - off.bins.classify(test.costs) / 9.0)))
                if name == "felt":
                    mae = float("nan")  # another scale
                print(f"| {seed} | {method} | {name} | {spearman(v, test.costs):.2f} | {mae:.3f} | "
                      + " | ".join(f"{med[n]:.2f}" for n in names) + f" | {ratio:.2f} |")  # fmt: skip
            sys.stdout.flush()


if __name__ == "__main__":
    main(
        sys.argv[1] if len(sys.argv) > 1 else "env1",
        [int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "0,1,2,3").split(",")],
    )
