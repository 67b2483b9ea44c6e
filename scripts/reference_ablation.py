"""Which of its features the gradient-boosted reference learns from (issue 30): the reference
(`fit_reference`'s model and settings) trained on one design seed's 500 samples and scored on
the next seed's, on subsets of `reference.patch_features`' columns.

    python scripts/reference_ablation.py env1 online all,wheel,whole,raw,stats,nowhole,wmax

Subsets: all; wheel (each wheel's mean, max, std of each channel: 36); whole (the whole
patch's: 9); raw (the 300 cells); stats (wheel + whole); nowhole (all but whole); wmax (the
whole patch's max of each channel: 3); wheel+wmax; chC (channel C's wheel and whole
statistics: 0 height, 1 slope, 2 roughness). Data seeds 0-3, each scored on the next.
"""

from __future__ import annotations

import sys

import numpy as np

from arte.experiments.reference import patch_features
from arte.metrics.stats import spearman
from arte.runners.samples import cache_path, load_set

WHOLE = 36  # the first whole-patch column: mean, max, std of channel c at WHOLE + 3 c + k


def columns(name: str, n: int) -> list[int]:
    """The feature columns of subset `name` among `n`."""
    every = list(range(n))
    wheel, whole = list(range(WHOLE)), list(range(WHOLE, WHOLE + 9))
    wmax = [WHOLE + 3 * c + 1 for c in range(3)]
    subsets = {
        "all": every,
        "wheel": wheel,
        "whole": whole,
        "raw": every[WHOLE + 9 :],
        "stats": wheel + whole,
        "nowhole": wheel + every[WHOLE + 9 :],
        "wmax": wmax,
        "wheel+wmax": wheel + wmax,
    }
    if name.startswith("ch"):
        c = int(name[2:])
        return [i for i in wheel if i // 12 == c] + [WHOLE + 3 * c + k for k in range(3)]
    return subsets[name]


def main(env: str, condition: str, names: str) -> None:
    from sklearn.ensemble import HistGradientBoostingRegressor

    def data(s: int) -> tuple[np.ndarray, np.ndarray]:
        st = load_set(cache_path("runs/cache", env, condition, s, 500), env, condition, s)
        return patch_features(np.asarray(st.patches)), np.asarray(st.costs, np.float64)

    res: dict[str, list[float]] = {}
    for s in (0, 1, 2, 3):
        (ftr, ytr), (fte, yte) = data(s), data(s + 1)
        for name in names.split(","):
            cols = columns(name, ftr.shape[1])
            model = HistGradientBoostingRegressor(
                max_iter=300, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=10,
                l2_regularization=1.0, early_stopping=False, random_state=s,
            )  # fmt: skip  (fit_reference's settings)
            model.fit(ftr[:, cols], ytr)
            res.setdefault(name, []).append(spearman(model.predict(fte[:, cols]), yte))
    for name, r in res.items():
        print(f"{env} {condition} {name}: held-out Spearman {np.mean(r):.2f} {np.round(r, 2)}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
