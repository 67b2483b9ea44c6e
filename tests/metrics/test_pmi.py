"""PMI (paper eqs. 6, 7) against values computed by hand on constructed signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core import ImuBatch
from arte.core.errors import ConfigError, InputError
from arte.metrics import PMIConfig, component_signals, pmi_max, pmi_scores, pmi_top, top_mean

RATE_HZ = 400.0
G = 9.80665


def _log(seconds: float, z=None, roll=None, pitch=None, yaw=None, t0: float = 0.0) -> ImuBatch:  # type: ignore[no-untyped-def]
    t = t0 + np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    acc = np.zeros((t.size, 3))
    acc[:, 2] = G + (z(t) if z else 0.0)
    gyr = np.zeros((t.size, 3))
    for k, f in enumerate((roll, pitch, yaw)):
        if f:
            gyr[:, k] = f(t)
    return ImuBatch(t, acc.astype(np.float32), gyr.astype(np.float32))


def _top_of_sine(amplitude: float, percent: float) -> float:
    """Mean of the top p of |A sin| over whole periods: A sin(pi p / 2) / (pi p / 2)."""
    half = math.pi * percent / 200.0
    return amplitude * math.sin(half) / half


def test_the_equations_by_hand() -> None:
    a = np.array([1.0, -3.0, 2.0, 0.5])
    j = np.array([10.0, -40.0, 20.0, 0.0])
    w = (1.0, 0.1, 0.01)
    # eq. (6): signed maxima, 2 and 20
    assert pmi_max(a, j, w) == pytest.approx(2 + 0.1 * 20 + 0.01 * 2 * 20)
    # eq. (7), top 50 % of 4 values = the 2 largest |.|: |a| (3 + 2) / 2, |j| (40 + 20) / 2
    assert pmi_top(a, j, 50, w) == pytest.approx(2.5 + 0.1 * 30 + 0.01 * 2.5 * 30)
    # top 1 % of 4 values is still one value: the largest |.|
    assert top_mean(a, 1) == 3.0 and top_mean(j, 1) == 40.0
    assert top_mean(np.arange(1, 201), 5) == pytest.approx(np.mean(np.arange(191, 201)))
    assert math.isnan(top_mean([], 5)) and math.isnan(pmi_max([], [], w))


def test_vertical_sine_gives_its_amplitude_and_jerk() -> None:
    amp, f = 1.5, 2.0
    scores = pmi_scores(_log(10.0, z=lambda t: amp * np.sin(2 * math.pi * f * t)))
    wa, wj, waj = scores.weights
    assert (wa, wj, waj) == pytest.approx((1.0, 0.05, 0.05 / G))
    # d/dt of A sin(wt), through the filter: the Savitzky-Golay slope over +-h (10 samples)
    # of a sine is w cos(wt) 3 (sin x - x cos x) / x^3, x = w h: 1 % less at 2 Hz
    w, h = 2 * math.pi * f, 10 / RATE_HZ
    x = w * h
    jamp = w * amp * 3 * (math.sin(x) - x * math.cos(x)) / x**3
    assert scores.scores["max"]["z"] == pytest.approx(
        wa * amp + wj * jamp + waj * amp * jamp, rel=3e-3
    )
    for n in (1.0, 5.0):
        a_n, j_n = _top_of_sine(amp, n), _top_of_sine(jamp, n)
        got = scores.scores[f"top{n:g}"]["z"]
        assert got == pytest.approx(wa * a_n + wj * j_n + waj * a_n * j_n, rel=3e-3)
    # nothing else moved
    for c in ("roll", "pitch", "yaw"):
        assert scores.scores["max"][c] == pytest.approx(0.0, abs=1e-6)
    assert scores.samples == 4000 and scores.duration_s == pytest.approx(10 - 1 / RATE_HZ)


def test_angular_components_are_rates_and_their_derivative() -> None:
    b, f = 0.3, 1.0
    log = _log(8.0, roll=lambda t: b * np.cos(2 * math.pi * f * t), yaw=lambda t: 0.2 + 0 * t)
    sig = component_signals(log)
    assert np.abs(sig["roll"].signal).max() == pytest.approx(b, rel=1e-3)
    assert np.abs(sig["roll"].jerk).max() == pytest.approx(2 * math.pi * f * b, rel=3e-3)
    # a steady turn: rate 0.2 rad/s, no angular acceleration
    assert sig["yaw"].signal == pytest.approx(0.2, abs=1e-6)
    assert np.abs(sig["yaw"].jerk).max() == pytest.approx(0.0, abs=1e-4)
    acc = component_signals(log, PMIConfig(angular="acceleration"))
    assert np.abs(acc["roll"].signal).max() == pytest.approx(2 * math.pi * f * b, rel=3e-3)


def test_max_is_signed_top_is_absolute() -> None:
    """Eq. (6) takes the maximum, eq. (7) ignores the direction (the paper's reason for it)."""
    w = (1.0, 0.0, 0.0)
    dip = lambda t: -4.0 * np.exp(-(((t - 3.0) / 0.05) ** 2))  # noqa: E731  one pothole
    s = pmi_scores(_log(6.0, z=dip), PMIConfig(w_a=1.0, w_j=0.0, w_aj=0.0))
    assert s.weights == w
    assert s.scores["max"]["z"] < 0.5  # the dip goes down; the signed max barely rises
    assert s.scores["top1"]["z"] > 3.0


def test_gravity_and_slow_tilt_are_removed() -> None:
    """A slow ramp of the vertical force (driving onto a slope) is not a felt acceleration."""
    ramp = lambda t: -0.5 * np.clip((t - 2.0) / 4.0, 0, 1)  # noqa: E731
    s = pmi_scores(_log(10.0, z=ramp))
    assert s.scores["top1"]["z"] < 0.15


def test_a_gap_in_the_log_does_not_make_a_jerk() -> None:
    sine = lambda t: 1.0 * np.sin(2 * math.pi * 2.0 * t)  # noqa: E731
    a = _log(5.0, z=sine)
    b = _log(5.0, z=lambda t: sine(t) + 1.0, t0=7.3)  # offset after a 2.3 s hole
    both = ImuBatch(
        np.concatenate([a.stamps_s, b.stamps_s]),
        np.concatenate([a.linear_acceleration, b.linear_acceleration]),
        np.concatenate([a.angular_velocity, b.angular_velocity]),
    )
    whole = pmi_scores(a).scores["max"]["z"]
    assert pmi_scores(both).scores["max"]["z"] == pytest.approx(whole, rel=0.05)


def test_bad_logs_and_configs_are_refused() -> None:
    log = _log(1.0)
    with pytest.raises(InputError, match="increase strictly"):
        pmi_scores(
            ImuBatch(log.stamps_s[::-1].copy(), log.linear_acceleration, log.angular_velocity)
        )
    bad = log.linear_acceleration.copy()
    bad[5, 2] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        pmi_scores(ImuBatch(log.stamps_s, bad, log.angular_velocity))
    short = ImuBatch(log.stamps_s[:2], log.linear_acceleration[:2], log.angular_velocity[:2])
    with pytest.raises(InputError, match="at least 3"):
        pmi_scores(short)
    tiny = ImuBatch(log.stamps_s[:4], log.linear_acceleration[:4], log.angular_velocity[:4])
    with pytest.raises(InputError, match="filter window"):
        pmi_scores(tiny)
    for kw in ({"top_percents": (0.0,)}, {"w_j": -1.0}, {"smooth_window_s": 0.0}, {"angular": "x"}):
        with pytest.raises(ConfigError):
            PMIConfig(**kw)  # type: ignore[arg-type]


def test_rows_follow_the_papers_table() -> None:
    rows = pmi_scores(_log(2.0, z=lambda t: np.sin(20 * t))).rows()
    assert [r[0] for r in rows[::4]] == ["PMI-Max", "PMI-abs-Top1%", "PMI-abs-Top5%"]
    assert [r[1] for r in rows[:4]] == ["z", "roll", "pitch", "yaw"]


def test_the_interval_of_one_ride_is_narrow_when_it_is_even_and_wide_when_a_few_shocks_decide() -> (
    None
):
    from arte.metrics.pmi import pmi_interval

    even = _log(40.0, z=lambda t: 1.0 * np.sin(2 * math.pi * 2.0 * t))
    est, lo, hi = pmi_interval(even, n_boot=200)
    assert est == pytest.approx(pmi_scores(even).scores["top5"]["z"], rel=1e-12)
    assert lo <= est * 1.001 and hi >= est * 0.999 and hi - lo < 0.02 * est

    def bursts(t: np.ndarray) -> np.ndarray:  # two 2 s bursts in a 40 s ride of light vibration
        loud = ((t > 10) & (t < 12)) | ((t > 30) & (t < 32))
        return np.where(loud, 4.0, 0.3) * np.sin(2 * math.pi * 2.0 * t)

    est2, lo2, hi2 = pmi_interval(_log(40.0, z=bursts), n_boot=200)
    assert lo2 <= est2 <= hi2 and hi2 - lo2 > 0.3 * est2  # it rests on two stretches
    with pytest.raises(InputError):
        pmi_interval(even, component="surge")
    with pytest.raises(InputError):
        pmi_interval(even, level=1.0)
