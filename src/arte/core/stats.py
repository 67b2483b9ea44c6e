"""Bounded running statistics for components that run for hours.

`RunningStats` summarises a stream of non-negative values (stage times, losses) in constant
memory: count, mean, min, max, any quantile from a logarithmic histogram (relative error at most
half a bin, 0.5 % by default), and the most recent values in a ring buffer. A histogram rather
than a P² estimator: it is exact up to the bin width at every quantile at once, mergeable, and
deterministic.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator

import numpy as np

from arte.core.errors import ConfigError, InputError


class RunningStats:
    """Constant-memory summary of a stream of values >= 0 (see the module docstring).

    Args:
        keep: how many of the latest values are kept (`recent`).
        lo, hi: range of the histogram; values below `lo` (zeros included) count in its first
            bin, values above `hi` in its last (their quantiles clamp to the observed min / max).
        rel: relative bin width.
    """

    __slots__ = ("_bins", "_counts", "_hi", "_lo", "_log_step", "count", "max", "min", "recent",
                 "total")  # fmt: skip

    def __init__(
        self, keep: int = 1024, lo: float = 1e-6, hi: float = 1e6, rel: float = 0.01
    ) -> None:
        if keep < 0 or not (0 < lo < hi) or not (0 < rel < 1):
            raise ConfigError(
                f"need keep >= 0, 0 < lo < hi, 0 < rel < 1; got {keep}, {lo}, {hi}, {rel}"
            )
        self._lo, self._hi = float(lo), float(hi)
        self._log_step = math.log1p(rel)
        self._bins = int(math.ceil(math.log(hi / lo) / self._log_step)) + 1
        self._counts = np.zeros(self._bins, np.int64)
        self.recent: deque[float] = deque(maxlen=keep)
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, value: float) -> None:
        """Add one value (finite, >= 0; anything else raises InputError and changes nothing)."""
        v = float(value)
        if not (math.isfinite(v) and v >= 0.0):
            raise InputError(f"RunningStats takes finite values >= 0, got {value!r}")
        if v <= self._lo:
            i = 0
        else:
            i = min(int(math.log(v / self._lo) / self._log_step) + 1, self._bins - 1)
        self._counts[i] += 1
        self.recent.append(v)
        self.count += 1
        self.total += v
        self.min = min(self.min, v)
        self.max = max(self.max, v)

    def extend(self, values: object) -> None:
        """Add many values."""
        for v in np.asarray(values, np.float64).ravel():
            self.add(float(v))

    @property
    def mean(self) -> float:
        """Mean of every value added (NaN if none)."""
        return self.total / self.count if self.count else math.nan

    def quantile(self, q: float) -> float:
        """The q-th percentile (q in [0, 100]) of every value added, to half a bin (within `lo`
        below `lo`); NaN if none."""
        if not 0.0 <= q <= 100.0:
            raise InputError(f"q must be in [0, 100], got {q}")
        if not self.count:
            return math.nan
        if q == 0.0:
            return self.min
        if q == 100.0:
            return self.max
        rank = q / 100.0 * self.count
        i = int(np.searchsorted(np.cumsum(self._counts), rank, side="left"))
        if i == 0:  # values <= lo (zeros): the smallest seen, within lo
            v = self.min
        elif i >= self._bins - 1:  # the overflow bin (>= hi): the largest seen
            v = self.max
        else:  # the geometric centre of bin i: [lo (1 + rel)^(i-1), lo (1 + rel)^i)
            v = self._lo * math.exp((i - 0.5) * self._log_step)
        return min(max(v, self.min), self.max)

    def clear(self) -> None:
        """Forget everything."""
        self._counts[:] = 0
        self.recent.clear()
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[float]:
        """The recent values, oldest first."""
        return iter(self.recent)

    def summary(self) -> dict[str, float]:
        """count, mean, p50, p95, p99, max."""
        return {
            "count": float(self.count),
            "mean": self.mean,
            "p50": self.quantile(50.0),
            "p95": self.quantile(95.0),
            "p99": self.quantile(99.0),
            "max": self.max if self.count else math.nan,
        }
