"""Perceived motion intensity (PMI): how hard a ride felt, from the IMU log (paper eqs. 6, 7).

For one motion component with signal a(t) and jerk j(t) = da/dt:

    PMI-Max          = w_a a_max      + w_j j_max      + w_aj a_max j_max             (6)
    PMI-abs-Top N %  = w_a |a|_N      + w_j |j|_N      + w_aj |a|_N |j|_N             (7)

where a_max, j_max are the largest values over the log and |a|_N, |j|_N the means of the top N %
of the absolute values. Eq. (6) is the original PMI of the paper's references and takes the
signed maximum; eq. (7) is the paper's variant that ignores the direction ("the direction does
not affect the perceived comfort") and looks at more than one instant.

The four components (paper Sec. V-A, "z, roll, pitch and yaw"):

- **z**: the linear vertical acceleration, m/s²: the IMU's body-z specific force less gravity.
  Gravity's share (and its slow change on slopes) is a moving mean over `gravity_window_s`
  (1 s: longer than a wheel's bump at the robot's speed, shorter than a slope change); near
  the ends of the log, the mean of the first or last whole window.
- **roll, pitch, yaw**: the angular motion about the body axes. The gyro measures rates, so
  the signal is the angular rate in rad/s and its jerk the angular acceleration
  (`angular="rate"`, the default: the paper's roll / pitch / yaw scores, 0.1–0.5, are the size
  of a ground robot's angular rates, not of its angular accelerations). `angular="acceleration"`
  takes one derivative more.

Jerk is a filtered derivative: a Savitzky–Golay fit (quadratic over `smooth_window_s` = 50 ms,
about the wheel-bump time at 1 m/s; the signal is smoothed with the same fit) so that sensor
noise, differentiated, does not dominate j_max. The log is cut at gaps (more than 2.5 median
sample periods) and each piece is filtered on its own; the half window at either end of a piece,
where the fit would extrapolate, is left out of the scores.

Weights: the paper does not give them. The defaults make every term an acceleration-sized
number: w_a = 1, w_j = τ (s) and w_aj = τ / g (s³/m), with τ = `jerk_time_s` = 0.05 s, the
filter's window (a jerk j sustained for τ changes the acceleration by j τ) and g = 9.81 m/s²
(the product term weighs a jerk-change j τ by the acceleration in units of g). For the angular
components the same weights apply to rad/s and rad/s².
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from arte.core.errors import ConfigError, InputError
from arte.core.limits import MAX_DURATION_S, check_number
from arte.core.types import ImuBatch

COMPONENTS = ("z", "roll", "pitch", "yaw")
GRAVITY_MPS2 = 9.80665
F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PMIConfig:
    """Weights and filters of the PMI scores (see the module docstring for the reasons).

    Attributes:
        w_a, w_j, w_aj: weights of eqs. (6) and (7); None takes the default derived from
            `jerk_time_s` (1, τ, τ / g).
        jerk_time_s: τ, the time scale that makes jerk an acceleration (default weights).
        top_percents: the N of PMI-abs-Top N % (the paper's 1 and 5).
        smooth_window_s: the Savitzky–Golay window of the signal and its derivative.
        gravity_window_s: the moving mean taken as gravity's share of the vertical force.
        angular: "rate" (roll / pitch / yaw signal = gyro rate) or "acceleration".
        max_gap_factor: a gap longer than this many median sample periods cuts the log.
    """

    w_a: float | None = None
    w_j: float | None = None
    w_aj: float | None = None
    jerk_time_s: float = 0.05
    top_percents: tuple[float, ...] = (1.0, 5.0)
    smooth_window_s: float = 0.05
    gravity_window_s: float = 1.0
    angular: Literal["rate", "acceleration"] = "rate"
    max_gap_factor: float = 2.5

    def __post_init__(self) -> None:
        for name in ("jerk_time_s", "smooth_window_s", "gravity_window_s", "max_gap_factor"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"PMIConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("w_a", "w_j", "w_aj"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"PMIConfig.{name} must be a finite weight >= 0, got {v!r}")
        if not self.top_percents or not all(0 < n <= 100 for n in self.top_percents):
            raise ConfigError(f"top_percents must lie in (0, 100], got {self.top_percents!r}")
        if self.angular not in ("rate", "acceleration"):
            raise ConfigError(f"angular must be 'rate' or 'acceleration', got {self.angular!r}")
        # Limits (docs/settings.md): windows and times at most a day, weights and the gap
        # factor at most 1e6, at most 100 percentages
        for name in ("jerk_time_s", "smooth_window_s", "gravity_window_s"):
            check_number("PMIConfig", name, getattr(self, name), lo=0, lo_open=True,
                         hi=MAX_DURATION_S)  # fmt: skip
        check_number("PMIConfig", "max_gap_factor", self.max_gap_factor, lo=0, lo_open=True,
                     hi=1e6)  # fmt: skip
        for name in ("w_a", "w_j", "w_aj"):
            v = getattr(self, name)
            if v is not None:
                check_number("PMIConfig", name, v, lo=0, hi=1e6)
        if len(self.top_percents) > 100:
            raise ConfigError(
                f"PMIConfig.top_percents: {len(self.top_percents)} values, at most 100"
            )

    @property
    def weights(self) -> tuple[float, float, float]:
        """(w_a, w_j, w_aj) with the defaults filled in."""
        tau = self.jerk_time_s
        return (
            1.0 if self.w_a is None else float(self.w_a),
            tau if self.w_j is None else float(self.w_j),
            tau / GRAVITY_MPS2 if self.w_aj is None else float(self.w_aj),
        )


def pmi_max(a: npt.ArrayLike, j: npt.ArrayLike, weights: tuple[float, float, float]) -> float:
    """Eq. (6) on a signal and its jerk: w_a a_max + w_j j_max + w_aj a_max j_max."""
    av, jv = np.asarray(a, np.float64), np.asarray(j, np.float64)
    if av.size == 0 or jv.size == 0:
        return float("nan")
    wa, wj, waj = weights
    am, jm = float(av.max()), float(jv.max())
    return wa * am + wj * jm + waj * am * jm


def top_mean(x: npt.ArrayLike, percent: float) -> float:
    """Mean of the top `percent` % of |x| (at least one value); NaN for an empty x."""
    v = np.abs(np.asarray(x, np.float64)).ravel()
    if v.size == 0:
        return float("nan")
    k = max(1, math.ceil(v.size * percent / 100.0 - 1e-9))
    return float(np.partition(v, v.size - k)[v.size - k :].mean())


def pmi_top(
    a: npt.ArrayLike, j: npt.ArrayLike, percent: float, weights: tuple[float, float, float]
) -> float:
    """Eq. (7): w_a |a|_N + w_j |j|_N + w_aj |a|_N |j|_N, N = `percent`."""
    wa, wj, waj = weights
    am, jm = top_mean(a, percent), top_mean(j, percent)
    return wa * am + wj * jm + waj * am * jm


def _segments(stamps: F64, max_gap_factor: float) -> list[slice]:
    """Pieces of the log without a gap longer than `max_gap_factor` median periods."""
    dt = np.diff(stamps)
    if dt.size == 0:
        return [slice(0, stamps.size)]
    cut = np.flatnonzero(dt > max_gap_factor * float(np.median(dt))) + 1
    bounds = [0, *cut.tolist(), stamps.size]
    return [slice(a, b) for a, b in itertools.pairwise(bounds)]


@dataclass(frozen=True, slots=True)
class ComponentSignals:
    """The filtered signal and its jerk of one component, over the kept pieces of the log."""

    signal: F64
    jerk: F64


def component_signals(
    imu: ImuBatch, config: PMIConfig | None = None
) -> dict[str, ComponentSignals]:
    """Per component (z, roll, pitch, yaw), the filtered signal and jerk (module docstring)."""
    cfg = config or PMIConfig()
    t = np.asarray(imu.stamps_s, np.float64)
    if t.size < 3:
        raise InputError(f"the IMU log has {t.size} samples; PMI needs at least 3")
    if not np.all(np.diff(t) > 0):
        raise InputError("the IMU log's stamps must increase strictly (sort and deduplicate it)")
    acc = np.asarray(imu.linear_acceleration, np.float64)
    gyro = np.asarray(imu.angular_velocity, np.float64)
    if not (np.isfinite(acc).all() and np.isfinite(gyro).all()):
        raise InputError("the IMU log holds non-finite values")
    out: dict[str, tuple[list[F64], list[F64]]] = {c: ([], []) for c in COMPONENTS}
    for seg in _segments(t, cfg.max_gap_factor):
        ts = t[seg]
        dt = float(np.median(np.diff(ts))) if ts.size > 1 else 0.0
        if dt <= 0:
            continue
        win = max(5, int(round(cfg.smooth_window_s / dt)) | 1)  # odd, >= 5 samples
        if ts.size < win:
            continue
        # gravity's share: a moving mean; within half a window of either end, the mean of the
        # first (last) whole window, not a padded one (padding would bias the ends)
        longest = ts.size if ts.size % 2 else ts.size - 1  # savgol windows are odd
        grav = min(int(round(cfg.gravity_window_s / dt)) | 1, longest)
        fz = acc[seg, 2]
        az = fz - (savgol_filter(fz, grav, 0, mode="interp") if grav >= 3 else fz.mean())
        signals = {"z": az}
        for k, name in enumerate(("roll", "pitch", "yaw")):
            w = gyro[seg, k]
            if cfg.angular == "acceleration":
                w = savgol_filter(w, win, 2, deriv=1, delta=dt)
            signals[name] = w
        keep = slice(win // 2, ts.size - win // 2)  # where the fit is centred, not extrapolated
        for name, x in signals.items():
            out[name][0].append(savgol_filter(x, win, 2)[keep])
            out[name][1].append(savgol_filter(x, win, 2, deriv=1, delta=dt)[keep])
    res = {}
    for name, (sig, jerk) in out.items():
        if not sig:
            raise InputError(
                f"no piece of the IMU log is longer than the {cfg.smooth_window_s:g} s filter window"
            )
        res[name] = ComponentSignals(np.concatenate(sig), np.concatenate(jerk))
    return res


@dataclass(frozen=True, slots=True)
class PMIScores:
    """PMI of one ride: `scores[metric][component]`, metric "max" or "top<N>" (e.g. "top1").

    Attributes:
        scores: the table.
        duration_s: the IMU log's span; samples: its length.
        weights: (w_a, w_j, w_aj) used.
    """

    scores: dict[str, dict[str, float]]
    duration_s: float
    samples: int
    weights: tuple[float, float, float]

    def rows(self) -> list[tuple[str, str, float]]:
        """(metric label as in the paper's Table II, component, value), in the paper's order."""
        label = {"max": "PMI-Max"}
        out: list[tuple[str, str, float]] = []
        for metric, per in self.scores.items():
            name = label.get(metric, f"PMI-abs-Top{metric[3:]}%")
            out.extend((name, c, per[c]) for c in COMPONENTS)
        return out

    def to_dict(self) -> dict[str, object]:
        return {
            "scores": self.scores,
            "duration_s": self.duration_s,
            "samples": self.samples,
            "weights": list(self.weights),
        }


def _percent_key(n: float) -> str:
    return f"top{n:g}"


def pmi_scores(imu: ImuBatch, config: PMIConfig | None = None) -> PMIScores:
    """PMI-Max and PMI-abs-Top N % for z, roll, pitch and yaw of an IMU log."""
    cfg = config or PMIConfig()
    sig = component_signals(imu, cfg)
    w = cfg.weights
    scores: dict[str, dict[str, float]] = {"max": {}}
    for c in COMPONENTS:
        scores["max"][c] = pmi_max(sig[c].signal, sig[c].jerk, w)
    for n in cfg.top_percents:
        scores[_percent_key(n)] = {c: pmi_top(sig[c].signal, sig[c].jerk, n, w) for c in COMPONENTS}
    t = imu.stamps_s
    return PMIScores(scores, float(t[-1] - t[0]), int(len(t)), w)


def pmi_interval(
    imu: ImuBatch,
    config: PMIConfig | None = None,
    percent: float = 5.0,
    component: str = "z",
    block_s: float = 5.0,
    n_boot: int = 1000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(estimate, low, high): PMI-abs-Top `percent` % of one component with a moving-block
    bootstrap interval over the ride.

    The filtered signal and jerk are cut into blocks of `block_s` seconds (the IMU's median
    period sets the length in samples); as many blocks as cover the ride are drawn with
    replacement, and the PMI of each resample is taken; the interval holds the central `level`
    of them. Blocks keep the shocks' own correlation (a bump lasts a few tenths of a second),
    so one ride's interval says how much its PMI rests on a few stretches. It is not a test
    across worlds: trials do that.
    """
    cfg = config or PMIConfig()
    if component not in COMPONENTS:
        raise InputError(f"component must be one of {COMPONENTS}, got {component!r}")
    if not (0 < level < 1) or n_boot < 1 or not block_s > 0:
        raise InputError(
            f"need 0 < level < 1, n_boot >= 1, block_s > 0; got {level}, {n_boot}, {block_s}"
        )
    sig = component_signals(imu, cfg)[component]
    w = cfg.weights
    est = pmi_top(sig.signal, sig.jerk, percent, w)
    dt = float(np.median(np.diff(np.asarray(imu.stamps_s, np.float64))))
    n = sig.signal.size
    b = max(1, min(n, int(round(block_s / dt))))
    k = int(np.ceil(n / b))
    starts = np.arange(0, n - b + 1)
    rng = np.random.default_rng(seed)
    vals = np.empty(n_boot)
    for i in range(n_boot):
        idx = (rng.choice(starts, size=k)[:, None] + np.arange(b)[None, :]).ravel()[:n]
        vals[i] = pmi_top(sig.signal[idx], sig.jerk[idx], percent, w)
    lo, hi = np.quantile(vals, [(1 - level) / 2, (1 + level) / 2])
    return float(est), float(lo), float(hi)
