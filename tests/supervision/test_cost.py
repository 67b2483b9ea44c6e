from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core import ConfigError, ImuBatch, InputError
from arte.supervision import CostBins, FeltCostConfig, felt_cost


def _imu(az: np.ndarray, wx: np.ndarray | None = None, wy: np.ndarray | None = None) -> ImuBatch:
    n = az.size
    acc = np.zeros((n, 3), np.float32)
    acc[:, 2] = az
    gyr = np.zeros((n, 3), np.float32)
    if wx is not None:
        gyr[:, 0] = wx
    if wy is not None:
        gyr[:, 1] = wy
    return ImuBatch(np.arange(n) / 200.0, acc, gyr)


def test_felt_cost_removes_gravity_and_reads_vertical_rms() -> None:
    t = np.arange(400) / 200.0
    assert felt_cost(_imu(np.full(400, 9.81))) == pytest.approx(0.0, abs=1e-5)
    # On a slope gravity projects to g cos(pitch): still no felt cost.
    assert felt_cost(_imu(np.full(400, 9.81 * math.cos(0.3)))) == pytest.approx(0.0, abs=1e-5)
    bumps = 9.81 + 2.0 * np.sin(2 * np.pi * 5 * t)
    assert felt_cost(_imu(bumps)) == pytest.approx(2.0 / math.sqrt(2), rel=1e-3)


def test_felt_cost_weights_roll_and_pitch() -> None:
    n = 200
    g = np.full(n, 9.81)
    roll = np.full(n, 0.4)
    cfg = FeltCostConfig(w_vertical=1.0, w_roll=0.5, w_pitch=2.0)
    assert felt_cost(_imu(g, wx=roll), cfg) == pytest.approx(0.2, rel=1e-5)
    assert felt_cost(_imu(g, wy=roll), cfg) == pytest.approx(0.8, rel=1e-5)
    assert math.isnan(felt_cost(_imu(g[:3])))
    with pytest.raises(ConfigError):
        FeltCostConfig(w_roll=-1.0)


def test_bins_are_equal_frequency_and_monotone(rng: np.random.Generator) -> None:
    costs = rng.gamma(2.0, 0.5, 5000)
    bins = CostBins.fit(costs, k=10)
    assert bins.k == 10
    counts = np.bincount(bins.classify(costs), minlength=10)
    assert counts.min() > 400 and counts.max() < 600
    grid = np.linspace(0, 6, 200)
    assert np.all(np.diff(bins.classify(grid)) >= 0)
    assert bins.classify([-1.0])[0] == 0 and bins.classify([100.0])[0] == 9
    assert CostBins.from_state_dict(bins.state_dict()) == bins


def test_bins_survive_ties_and_reject_bad_input() -> None:
    costs = np.concatenate([np.zeros(900), np.linspace(0.1, 1.0, 100)])
    bins = CostBins.fit(costs, k=5)
    assert np.all(np.diff(bins.edges) > 0)
    with pytest.raises(InputError, match="at least k"):
        CostBins.fit([1.0, 2.0], k=5)
    with pytest.raises(InputError, match="strictly increasing"):
        CostBins((1.0, 1.0))
    with pytest.raises(InputError, match="non-finite"):
        bins.classify([math.nan])


def test_expected_cost_spans_zero_to_one() -> None:
    bins = CostBins((1.0, 2.0, 3.0))
    p = np.eye(4, dtype=np.float32)
    assert np.allclose(bins.expected_cost(p), [0, 1 / 3, 2 / 3, 1])
    assert bins.expected_cost(np.full((2, 2, 4), 0.25)).shape == (2, 2)
    with pytest.raises(InputError, match="4 classes"):
        bins.expected_cost(np.ones((3, 5)))


def test_the_median_readout_follows_the_mass_and_agrees_where_it_is_symmetric() -> None:
    from arte.supervision.cost import READOUTS, median_level, readout_level

    k = 5
    point = np.eye(k)
    assert np.allclose(median_level(point), np.arange(k) / (k - 1))  # a sure class is itself
    flat = np.full(k, 1 / k)
    assert median_level(flat) == pytest.approx(0.5)  # symmetric: the middle, as E[k]
    # a flat softmax with a peak: the median sits nearer the peak than the mean does
    peaked = np.full(k, 0.1)
    peaked[-1] = 0.6
    assert median_level(peaked) > float(peaked @ (np.arange(k) / (k - 1)))
    # moving mass upward never lowers it; it moves continuously with the probabilities
    rng = np.random.default_rng(0)
    p = rng.dirichlet(np.ones(k), 200)
    q = p.copy()
    q[:, -1] += 0.05
    q[:, 0] -= np.minimum(q[:, 0], 0.05)
    q /= q.sum(1, keepdims=True)
    assert np.all(median_level(q) >= median_level(p) - 1e-6)
    eps = p + 1e-4 * rng.normal(size=p.shape)
    eps = np.clip(eps, 0, None) / np.clip(eps, 0, None).sum(1, keepdims=True)
    assert np.abs(median_level(eps) - median_level(p)).max() < 0.01
    v = median_level(rng.dirichlet(np.ones(k), (3, 4)))
    assert v.shape == (3, 4) and v.min() >= 0 and v.max() <= 1
    assert set(READOUTS) == {"median", "expected"}
    with pytest.raises(InputError, match="readout"):
        readout_level(p, "mode")
