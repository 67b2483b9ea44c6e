"""What the benchmark check asks of the samples (`arte sim benchmark`, items 3-5 of
`arte.experiments.benchmark`): can C_n tell the road from each detour band (`separability`),
does the reference learn the band order (`band_order`), and how well does it rank held out by
seed (`reference_spearman`). The gradient-boosted reference only, never a learner of the loop."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from arte.core.errors import ConfigError
from arte.runners.samples import SampleSet

BANDS = ("direct", "north", "south")
"""The route bands: the road (`direct`) and the two detours."""
BAND_Y = {"direct": 0.0, "north": 10.0, "south": -10.0}
BAND_HALF_M = 2.0
"""A sample is in a band when its position lies within this of the band's centre line (the
bands are 6 m wide: 1 m of margin for the odometry's drift and the patch's extent)."""
BAND_X = (-12.0, 12.0)


def sample_bands(s: SampleSet, env: str) -> np.ndarray:
    """(B,) band name of each sample ("" outside every band), from its odometry position and
    the environment's start pose (the odometry frame's origin)."""
    from arte.sim.envs import get_env

    x0, y0, yaw = get_env(env).start
    c, sn = math.cos(yaw), math.sin(yaw)
    wx = x0 + c * s.xy[:, 0] - sn * s.xy[:, 1]
    wy = y0 + sn * s.xy[:, 0] + c * s.xy[:, 1]
    out = np.full(len(s.xy), "", dtype=object)
    inside_x = (wx >= BAND_X[0]) & (wx <= BAND_X[1])
    for b in BANDS:
        out[inside_x & (np.abs(wy - BAND_Y[b]) <= BAND_HALF_M)] = b
    return out


def _sklearn() -> Any:
    try:
        import sklearn.ensemble
        import sklearn.metrics
    except ImportError as e:  # pragma: no cover - the dev extra has it
        raise ConfigError(
            "the benchmark check needs scikit-learn: pip install scikit-learn (the dev extra)"
        ) from e
    return sklearn


def separability(
    sets: Mapping[int, SampleSet], env: str, seed: int = 0
) -> dict[str, dict[str, float]]:
    """{detour: {"auc": pooled held-out AUC, "min": least per-seed AUC, "n": test samples}}:
    road against each detour band, a gradient-boosted classifier on the patch features,
    trained on every seed but one and scored on that one (each seed in turn)."""
    from arte.experiments.reference import patch_features

    sk = _sklearn()
    feats = {sd: patch_features(s.patches) for sd, s in sets.items()}
    bands = {sd: sample_bands(s, env) for sd, s in sets.items()}
    out: dict[str, dict[str, float]] = {}
    for other in ("north", "south"):
        scores: list[np.ndarray] = []
        labels: list[np.ndarray] = []
        per_seed: list[float] = []
        for test in sets:
            tx = [feats[sd][np.isin(bands[sd], ("direct", other))] for sd in sets if sd != test]
            ty = [
                bands[sd][np.isin(bands[sd], ("direct", other))] == "direct"
                for sd in sets
                if sd != test
            ]
            m = np.isin(bands[test], ("direct", other))
            x, y = np.concatenate(tx), np.concatenate(ty).astype(int)
            yt = (bands[test][m] == "direct").astype(int)
            if np.unique(y).size < 2 or np.unique(yt).size < 2:
                continue
            clf = sk.ensemble.HistGradientBoostingClassifier(
                max_iter=200, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=10,
                early_stopping=False, random_state=seed,
            )  # fmt: skip
            clf.fit(x, y)
            p = clf.predict_proba(feats[test][m])[:, 1]
            per_seed.append(float(sk.metrics.roc_auc_score(yt, p)))
            scores.append(p)
            labels.append(yt)
        if not scores:
            out[other] = {"auc": math.nan, "min": math.nan, "n": 0}
            continue
        ally = np.concatenate(labels)
        out[other] = {
            "auc": float(sk.metrics.roc_auc_score(ally, np.concatenate(scores))),
            "min": float(min(per_seed)),
            "n": int(ally.size),
        }
    return out


def _regressor(seed: int) -> Any:
    sk = _sklearn()
    return sk.ensemble.HistGradientBoostingRegressor(
        max_iter=300,
        learning_rate=0.05,
        max_leaf_nodes=15,
        min_samples_leaf=10,
        l2_regularization=1.0,
        early_stopping=False,
        random_state=seed,
    )  # fmt: skip  (fit_reference's settings)


def band_order(
    sets: Mapping[int, SampleSet], env: str, true_order: Sequence[str]
) -> list[dict[str, Any]]:
    """For each seed in turn (the next one cyclically as its test): the reference trained on
    that seed's samples, its median prediction per band on the test seed's samples, the order
    it gives and whether it is `true_order` (cheapest first)."""
    from arte.experiments.reference import patch_features

    seeds = list(sets)
    out = []
    for i, train in enumerate(seeds):
        test = seeds[(i + 1) % len(seeds)]
        reg = _regressor(train)
        reg.fit(patch_features(sets[train].patches), sets[train].costs)
        pred = reg.predict(patch_features(sets[test].patches))
        bands = sample_bands(sets[test], env)
        med = {b: float(np.median(pred[bands == b])) if np.sum(bands == b) >= 5 else math.nan
               for b in BANDS}  # fmt: skip
        known = all(np.isfinite(v) for v in med.values())
        order = sorted(BANDS, key=lambda b: med[b]) if known else []
        out.append({
            "train": train, "test": test, "medians": med, "order": order,
            "n": {b: int(np.sum(bands == b)) for b in BANDS},
            "hit": bool(known and order == list(true_order)),
        })  # fmt: skip
    return out


def reference_spearman(sets: Mapping[int, SampleSet]) -> dict[int, float]:
    """{test seed: Spearman}: the reference trained on every other seed's samples."""
    from arte.experiments.reference import fit_reference

    out = {}
    for test in sets:
        train = [s for sd, s in sets.items() if sd != test]
        x = np.concatenate([s.patches for s in train])
        y = np.concatenate([s.costs for s in train])
        out[test] = fit_reference(x, y, sets[test].patches, sets[test].costs).spearman
    return out
