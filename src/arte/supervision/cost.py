"""The robot traversability cost C_r: what the robot felt, from its IMU, and its K classes.

The paper's eq. (3), which defines C_r, is missing from our text; it says C_r focuses on vertical
motion and that the largest gains show in the z component of PMI. We define

    C_r = w_vertical * RMS(a_z - mean(a_z)) + w_roll * RMS(omega_x) + w_pitch * RMS(omega_y)

over the IMU samples taken while the wheels crossed the patch, where a_z is the body-z specific
force (the accelerometer's z axis) and omega_x, omega_y the roll and pitch rates. Subtracting the
window mean removes gravity (g cos(roll) cos(pitch) on a steady slope) without needing the
orientation, so the measure reads the same on a slope and on the flat. Vertical RMS is the
classic ride-comfort measure (ISO 2631 weights the vertical axis most); roll and pitch rates
add what a bump under one wheel does to the body. The weights convert rad/s into m/s^2-like
units and are config fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.errors import ConfigError, InputError
from arte.core.types import F32, ImuBatch


@dataclass(frozen=True, slots=True)
class FeltCostConfig:
    """Weights of C_r (see the module docstring).

    Attributes:
        w_vertical: weight of the RMS of gravity-removed vertical acceleration (m/s^2).
        w_roll: weight of the RMS roll rate, (m/s^2) per (rad/s).
        w_pitch: weight of the RMS pitch rate, (m/s^2) per (rad/s).
        min_samples: fewest IMU samples a window needs for a cost.
    """

    w_vertical: float = 1.0
    w_roll: float = 0.5
    w_pitch: float = 0.5
    min_samples: int = 5

    def __post_init__(self) -> None:
        for name in ("w_vertical", "w_roll", "w_pitch"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"FeltCostConfig.{name} must be >= 0, got {v!r}")
        if self.w_vertical + self.w_roll + self.w_pitch <= 0:
            raise ConfigError("FeltCostConfig needs at least one positive weight")
        if self.min_samples < 2:
            raise ConfigError(f"FeltCostConfig.min_samples must be >= 2, got {self.min_samples}")


def felt_cost(imu: ImuBatch, config: FeltCostConfig | None = None) -> float:
    """C_r of one window of IMU samples; NaN if fewer than `min_samples` finite samples."""
    cfg = config or FeltCostConfig()
    acc = imu.linear_acceleration
    gyr = imu.angular_velocity
    ok = np.isfinite(acc).all(axis=1) & np.isfinite(gyr).all(axis=1)
    if int(ok.sum()) < cfg.min_samples:
        return math.nan
    az = acc[ok, 2].astype(np.float64)
    vertical = float(np.sqrt(np.mean((az - az.mean()) ** 2)))
    roll = float(np.sqrt(np.mean(gyr[ok, 0].astype(np.float64) ** 2)))
    pitch = float(np.sqrt(np.mean(gyr[ok, 1].astype(np.float64) ** 2)))
    return cfg.w_vertical * vertical + cfg.w_roll * roll + cfg.w_pitch * pitch


def expected_level(probs: np.ndarray, axis: int = -1) -> F32:
    """E[class] / (K - 1) in [0, 1] for class probabilities along `axis` (the costmap's cost and
    `CostBins.expected_cost`)."""
    p = np.moveaxis(np.asarray(probs, dtype=np.float32), axis, -1)
    k = p.shape[-1]
    levels = np.arange(k, dtype=np.float32) / (k - 1)
    return np.clip(p @ levels, 0.0, 1.0).astype(np.float32)


def median_level(probs: np.ndarray, axis: int = -1) -> F32:
    """The median class / (K - 1) in [0, 1] for class probabilities along `axis`, each class
    spread uniformly over [k - 1/2, k + 1/2] (so the median moves continuously with the
    probabilities): k* - 1/2 + (1/2 - P(class < k*)) / p_k*, k* the first class whose
    cumulative probability reaches 1/2.

    The costmap's readout (`CostmapConfig.readout` "median"): the Bayes estimate of an ordinal
    class under absolute error, where the expected class is under squared error. A nearly
    flat softmax's tails pull the expected class toward the middle of the scale whatever the
    mode; the median follows the mass (docs/arte.md, "The readout")."""
    p = np.moveaxis(np.asarray(probs, dtype=np.float64), axis, -1)
    k = p.shape[-1]
    cdf = np.cumsum(p, axis=-1)
    total = cdf[..., -1:]
    half = 0.5 * np.where(total > 0, total, 1.0)
    first = np.minimum((cdf < half).sum(axis=-1, keepdims=True), k - 1)
    below = np.where(first > 0, np.take_along_axis(cdf, np.maximum(first - 1, 0), -1), 0.0)
    pk = np.take_along_axis(p, first, -1)
    frac = np.where(pk > 0, (half - below) / np.where(pk > 0, pk, 1.0), 0.5)
    med = first - 0.5 + np.clip(frac, 0.0, 1.0)
    return np.clip(med[..., 0] / (k - 1), 0.0, 1.0).astype(np.float32)


READOUTS = ("median", "expected")
"""The costmap's readouts of the class probabilities (`CostmapConfig.readout`)."""


def readout_level(probs: np.ndarray, readout: str = "median", axis: int = -1) -> F32:
    """`median_level` or `expected_level` of probabilities along `axis` by name."""
    if readout == "median":
        return median_level(probs, axis)
    if readout == "expected":
        return expected_level(probs, axis)
    raise InputError(f"readout must be one of {READOUTS}, got {readout!r}")


def normalised_entropy(probs: np.ndarray, axis: int = -1) -> F32:
    """Predictive entropy over log K, in [0, 1], for class probabilities along `axis` (the
    costmap's uncertainty)."""
    p = np.moveaxis(np.asarray(probs, dtype=np.float32), axis, -1)
    k = p.shape[-1]
    h = -(p * np.log(np.maximum(p, 1e-12))).sum(-1) / math.log(k)
    return np.clip(h, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True, slots=True)
class CostBins:
    """Discretisation of C_r into K classes, fixed from the offline data and stored with the model.

    Class k holds costs in [edges[k-1], edges[k]) (class 0 below edges[0], class K-1 from
    edges[-1] up). The classes define the cross-entropy loss and the entropy sigma of
    Algorithm 1; the costmap reads the expected class index scaled to [0, 1].

    Attributes:
        edges: (K-1,) strictly increasing interior edges.
    """

    edges: tuple[float, ...]

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=np.float64)
        if e.ndim != 1 or e.size < 1 or not np.isfinite(e).all() or np.any(np.diff(e) <= 0):
            raise InputError(
                f"CostBins.edges must be finite and strictly increasing, got {self.edges!r}"
            )

    @property
    def k(self) -> int:
        """Number of classes."""
        return len(self.edges) + 1

    @classmethod
    def fit(cls, costs: npt.ArrayLike, k: int = 10) -> CostBins:
        """Equal-frequency bins from offline costs (quantiles), so every class is populated.

        Ties (many equal costs) fall back to evenly spaced edges between the 1st and 99th
        percentile where the quantiles coincide.
        """
        c = np.asarray(costs, dtype=np.float64).ravel()
        c = c[np.isfinite(c)]
        if k < 2:
            raise InputError(f"CostBins.fit needs k >= 2, got {k}")
        if c.size < k:
            raise InputError(f"CostBins.fit needs at least k={k} finite costs, got {c.size}")
        edges = np.quantile(c, np.arange(1, k) / k)
        if np.any(np.diff(edges) <= 0):
            lo, hi = np.percentile(c, [1, 99])
            if hi <= lo:
                hi = lo + 1e-6
            even = np.linspace(lo, hi, k + 1)[1:-1]
            edges = np.maximum.accumulate(
                np.where(np.diff(edges, prepend=-np.inf) > 0, edges, even)
            )
            edges = edges + np.arange(k - 1) * 1e-9  # strictly increasing
        return cls(tuple(float(e) for e in edges))

    def classify(self, costs: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Class indices (int64) of the given costs; NaN raises InputError."""
        c = np.asarray(costs, dtype=np.float64)
        if not np.isfinite(c).all():
            raise InputError("CostBins.classify got non-finite costs")
        return np.searchsorted(np.asarray(self.edges), c, side="right").astype(np.int64)

    def expected_cost(self, probs: np.ndarray) -> F32:
        """E[class] / (K - 1) in [0, 1] for probabilities over the last axis."""
        p = np.asarray(probs, dtype=np.float32)
        if p.shape[-1] != self.k:
            raise InputError(
                f"expected_cost needs {self.k} classes on the last axis, got {p.shape}"
            )
        return expected_level(p, axis=-1)

    def level(self, probs: np.ndarray, readout: str = "median") -> F32:
        """The costmap's readout of probabilities over the last axis, in [0, 1]: "median"
        (`median_level`) or "expected" (`expected_cost`)."""
        p = np.asarray(probs, dtype=np.float32)
        if p.shape[-1] != self.k:
            raise InputError(f"level needs {self.k} classes on the last axis, got {p.shape}")
        return readout_level(p, readout, axis=-1)

    def state_dict(self) -> dict[str, list[float]]:
        return {"edges": list(self.edges)}

    @classmethod
    def from_state_dict(cls, state: dict[str, list[float]]) -> CostBins:
        if "edges" not in state:
            raise InputError(f"CostBins state needs 'edges', got keys {sorted(state)}")
        return cls(tuple(float(e) for e in state["edges"]))
