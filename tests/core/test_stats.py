from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import ConfigError, InputError
from arte.core.stats import RunningStats


@pytest.mark.parametrize("dist", ["lognormal", "uniform", "exponential"])
def test_quantiles_match_numpy_within_half_a_bin(dist: str) -> None:
    rng = np.random.default_rng(0)
    x = {
        "lognormal": rng.lognormal(1.0, 1.0, 20_000),
        "uniform": rng.uniform(0.5, 30.0, 20_000),
        "exponential": rng.exponential(5.0, 20_000),
    }[dist]
    st = RunningStats(keep=100)
    st.extend(x)
    for q in (1, 10, 50, 90, 95, 99, 99.9):
        exact = float(np.percentile(x, q, method="inverted_cdf"))
        assert st.quantile(q) == pytest.approx(exact, rel=0.006)
    assert st.count == x.size and st.mean == pytest.approx(x.mean())
    assert st.quantile(0) == x.min() and st.quantile(100) == x.max()


def test_memory_is_bounded_and_recent_values_are_the_latest() -> None:
    st = RunningStats(keep=10)
    size = st._counts.nbytes
    st.extend(np.arange(1, 100_001, dtype=float))
    assert st._counts.nbytes == size
    assert list(st) == [float(v) for v in range(99_991, 100_001)]
    assert len(st) == 100_000


def test_zeros_and_out_of_range_values_clamp_to_what_was_seen() -> None:
    st = RunningStats(lo=1e-3, hi=10.0)
    st.extend([0.0, 0.0, 0.0, 50.0])
    assert st.quantile(50) == 0.0 and st.min == 0.0
    assert st.quantile(99) == 50.0  # the last bin clamps to the observed max
    assert math.isnan(RunningStats().quantile(50))


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_bad_values_raise_and_change_nothing(bad: float) -> None:
    st = RunningStats()
    st.add(1.0)
    with pytest.raises(InputError):
        st.add(bad)
    assert st.count == 1 and list(st) == [1.0]


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        RunningStats(lo=0.0)
    with pytest.raises(InputError):
        RunningStats().quantile(101)


def test_clear_and_summary() -> None:
    st = RunningStats()
    st.extend([1.0, 2.0, 3.0])
    assert st.summary()["max"] == 3.0
    st.clear()
    assert st.count == 0 and not list(st) and math.isnan(st.summary()["mean"])
