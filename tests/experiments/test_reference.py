"""The gradient-boosted reference on C_n patches."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from arte.core.errors import InputError
from arte.experiments.reference import fit_reference, held_out_by_group, patch_features

pytest.importorskip("sklearn")
from threadpoolctl import threadpool_limits  # ships with scikit-learn

N = 10


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    """One OpenMP thread: on a small shared machine, spinning threads slow the fit ten-fold."""
    with threadpool_limits(limits=1):
        yield


def _patches(seed: int, b: int = 600) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
    rng = np.random.default_rng(seed)
    patches = rng.uniform(0.0, 1.0, (b, 3, N, N)).astype(np.float32)
    groups = np.repeat([0, 1, 2], b // 3)
    return patches, groups, rng


def test_patch_features_shape_and_quadrants() -> None:
    x = np.zeros((2, 3, N, N), np.float32)
    x[1, 2, : N // 2, : N // 2] = 1.0  # roughness under the front-left wheel
    x[1, 0, N // 2 :, N // 2 :] = 0.5  # height under the rear-right wheel
    f = patch_features(x)
    assert f.shape == (2, 45 + 3 * N * N) and f.dtype == np.float32
    # per-wheel block: channel c, quadrant q, stat s at 12 c + 3 q + s
    assert f[1, 12 * 2 + 3 * 0 + 0] == 1.0  # roughness FL mean
    assert f[1, 12 * 2 + 3 * 1 + 1] == 0.0  # roughness FR max
    assert f[1, 12 * 0 + 3 * 3 + 0] == 0.5  # height RR mean
    assert f[1, 36 + 3 * 2 + 0] == pytest.approx(0.25)  # roughness whole-mosaic mean
    np.testing.assert_array_equal(f[:, 45:], x.reshape(2, -1))
    with pytest.raises(InputError, match="shape"):
        patch_features(np.zeros((2, 2, N, N)))
    with pytest.raises(InputError, match="even"):
        patch_features(np.zeros((2, 3, 5, 5)))


def test_held_out_reference_learns_front_left_roughness() -> None:
    patches, groups, rng = _patches(0)
    costs = 3.0 * patches[:, 2, : N // 2, : N // 2].mean(axis=(1, 2)) + 0.05 * rng.standard_normal(
        600
    )
    res = held_out_by_group(patches, costs, groups, test_group=2, seed=0)
    assert (res.n_train, res.n_test) == (400, 200)
    assert res.spearman > 0.8
    assert res.r2 > 0.5
    assert res.to_json()["n_test"] == 200


def test_reference_on_noise_learns_nothing() -> None:
    patches, groups, rng = _patches(1)
    costs = rng.standard_normal(600)
    res = held_out_by_group(patches, costs, groups, test_group=0, seed=0)
    assert abs(res.spearman) < 0.25
    assert res.spearman_train > res.spearman  # it does fit the training noise


def test_reference_rejects_too_few_samples_and_unknown_group() -> None:
    patches, groups, rng = _patches(2, b=60)
    costs = rng.uniform(0, 1, 60)
    with pytest.raises(InputError, match="test samples"):
        fit_reference(patches[:15], costs[:15], patches[15:], costs[15:])
    with pytest.raises(InputError, match="test samples"):
        fit_reference(patches[:55], costs[:55], patches[55:], costs[55:])
    with pytest.raises(InputError, match="test_group 7"):
        held_out_by_group(patches, costs, groups, test_group=7)
