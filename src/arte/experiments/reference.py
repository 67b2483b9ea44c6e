"""What can be learned from C_n patches: a gradient-boosted reference model.

A HistGradientBoostingRegressor on hand-made features of the wheel-patch mosaics (per wheel and
whole-patch statistics of each channel, plus the raw cells) gives a reference for how much of
the felt cost the C_n patches explain at all. It is tested held out by group (e.g. by seed),
never split at random among overlapping patches.

scikit-learn is a dev/bench dependency: it is imported inside the functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arte.core.errors import ConfigError, InputError
from arte.metrics.stats import spearman
from arte.sweep.records import Record

MIN_TRAIN = 20
MIN_TEST = 10


def patch_features(patches: np.ndarray) -> np.ndarray:
    """Features of (B, 3, N, N) wheel-patch mosaics: (B, 45 + 3 N^2) float32.

    Columns: for each channel (height, slope, roughness) and each wheel quadrant (front-left,
    front-right, rear-left, rear-right) the mean, max and std (36); for each channel the mean,
    max and std over the whole mosaic (9); then the flattened patch (3 N^2, C order).
    """
    x = np.asarray(patches)
    if x.ndim != 4 or x.shape[1] != 3 or x.shape[2] != x.shape[3]:
        raise InputError(f"patches must have shape (B, 3, N, N), got {x.shape}")
    n = x.shape[2]
    if n < 2 or n % 2:
        raise InputError(f"the patch side N must be even and >= 2, got {n}")
    if not np.issubdtype(x.dtype, np.number) or np.issubdtype(x.dtype, np.complexfloating):
        raise InputError(f"patches must be real numbers, got dtype {x.dtype}")
    x = x.astype(np.float32, copy=False)
    if not np.all(np.isfinite(x)):
        raise InputError("patches contain NaN or inf values (unknown cells must be 0)")
    b, h = x.shape[0], n // 2
    # (B, 3, 2, h, 2, h) -> (B, 3, row half, col half, h, h): quadrants FL, FR, RL, RR
    quads = x.reshape(b, 3, 2, h, 2, h).transpose(0, 1, 2, 4, 3, 5).reshape(b, 3, 4, h * h)
    per_wheel = np.stack([quads.mean(-1), quads.max(-1), quads.std(-1)], axis=-1)
    whole = x.reshape(b, 3, n * n)
    per_channel = np.stack([whole.mean(-1), whole.max(-1), whole.std(-1)], axis=-1)
    feats = np.concatenate(
        [per_wheel.reshape(b, 36), per_channel.reshape(b, 9), x.reshape(b, 3 * n * n)], axis=1
    )
    return feats.astype(np.float32, copy=False)


@dataclass(frozen=True)
class ReferenceResult(Record):
    """The reference's fit: test Spearman and R², train Spearman, sample counts."""

    spearman: float
    r2: float
    n_train: int
    n_test: int
    spearman_train: float


def _costs(y: np.ndarray, n: int, name: str) -> np.ndarray:
    v = np.asarray(y, dtype=np.float64)
    if v.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} contains NaN or inf costs (drop or clip them first)")
    return v


def fit_reference(
    train_x: np.ndarray,
    train_y: np.ndarray,
    test_x: np.ndarray,
    test_y: np.ndarray,
    seed: int = 0,
) -> ReferenceResult:
    """Fit the gradient-boosted reference on (B, 3, N, N) patches and (B,) costs; score the test.

    Raises ConfigError if scikit-learn is missing, InputError if fewer than 20 train or 10 test
    samples.
    """
    try:
        from sklearn.ensemble import HistGradientBoostingRegressor
        from sklearn.metrics import r2_score
    except ImportError as e:
        raise ConfigError(
            "the gradient-boosted reference needs scikit-learn: pip install scikit-learn "
            "(the dev extra)"
        ) from e
    fx_train = patch_features(train_x)
    fx_test = patch_features(test_x)
    if fx_train.shape[1] != fx_test.shape[1]:
        raise InputError(
            f"train and test patches differ in size: {np.shape(train_x)} vs {np.shape(test_x)}"
        )
    y_train = _costs(train_y, fx_train.shape[0], "train_y")
    y_test = _costs(test_y, fx_test.shape[0], "test_y")
    if y_train.size < MIN_TRAIN or y_test.size < MIN_TEST:
        raise InputError(
            f"the reference needs >= {MIN_TRAIN} train and >= {MIN_TEST} test samples, got "
            f"{y_train.size} and {y_test.size}"
        )
    model = HistGradientBoostingRegressor(
        max_iter=300,
        learning_rate=0.05,
        max_leaf_nodes=15,
        min_samples_leaf=10,
        l2_regularization=1.0,
        early_stopping=False,  # "auto" would hold out a random split above 10k samples
        random_state=seed,
    )
    model.fit(fx_train, y_train)
    pred_test = model.predict(fx_test)
    pred_train = model.predict(fx_train)
    return ReferenceResult(
        spearman=spearman(pred_test, y_test),
        r2=float(r2_score(y_test, pred_test)),
        n_train=int(y_train.size),
        n_test=int(y_test.size),
        spearman_train=spearman(pred_train, y_train),
    )


def held_out_by_group(
    patches: np.ndarray,
    costs: np.ndarray,
    groups: np.ndarray,
    test_group: object,
    seed: int = 0,
) -> ReferenceResult:
    """Train on every group but `test_group` (e.g. every seed but one), test on `test_group`.

    Args:
        patches: (B, 3, N, N) mosaics.
        costs: (B,) felt costs.
        groups: (B,) labels.
        test_group: the held-out label.
    """
    x = np.asarray(patches)
    g = np.asarray(groups)
    if x.ndim != 4:
        raise InputError(f"patches must have shape (B, 3, N, N), got {x.shape}")
    if g.shape != (x.shape[0],):
        raise InputError(f"groups must have shape ({x.shape[0]},), got {g.shape}")
    y = _costs(costs, x.shape[0], "costs")
    test = g == test_group
    if not np.any(test):
        raise InputError(f"test_group {test_group!r} is not among the groups {np.unique(g)}")
    return fit_reference(x[~test], y[~test], x[test], y[test], seed=seed)
