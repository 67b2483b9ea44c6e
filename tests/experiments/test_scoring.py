"""The costmap-vs-truth scorer: statistics, bootstrap intervals, convention, report."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import spearmanr

from arte.core.errors import InputError
from arte.experiments.data.scoring import PlaceScore, score, to_scored, write_report
from arte.metrics.stats import Interval, Stat, bootstrap, mae, spearman

RHO = 0.7
TRUE_SPEARMAN = 6.0 / math.pi * math.asin(RHO / 2.0)  # ≈ 0.683


def _bivariate(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    y = RHO * x + math.sqrt(1.0 - RHO**2) * rng.standard_normal(n)
    return x, y


def test_spearman_matches_scipy_with_ties_and_ignores_nonfinite() -> None:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 5, 50).astype(float)
    b = a + rng.integers(0, 3, 50)
    assert spearman(a, b) == pytest.approx(spearmanr(a, b).statistic, abs=1e-12)
    a2, b2 = np.append(a, [np.nan, 1.0]), np.append(b, [2.0, np.inf])
    assert spearman(a2, b2) == pytest.approx(spearman(a, b), abs=1e-12)
    assert math.isnan(spearman([1.0, 2.0], [1.0, 2.0]))
    assert math.isnan(spearman([1.0, 1.0, 1.0, 1.0], [1.0, 2.0, 3.0, 4.0]))
    assert mae([0.0, 1.0, np.nan], [0.5, 0.0, 3.0]) == pytest.approx(0.75)
    assert math.isnan(mae([np.nan], [1.0]))


def test_bootstrap_of_known_correlation() -> None:
    x, y = _bivariate(400, seed=7)
    t0 = time.perf_counter()
    iv = bootstrap(spearman, x, y, n_boot=2000, seed=1)
    assert time.perf_counter() - t0 < 1.0
    assert abs(iv.estimate - TRUE_SPEARMAN) < 0.08
    assert iv.low <= TRUE_SPEARMAN <= iv.high
    assert 0.05 < iv.high - iv.low < 0.25


def test_bootstrap_interval_covers_the_truth() -> None:
    covered = 0
    for rep in range(40):
        x, y = _bivariate(120, seed=1000 + rep)
        iv = bootstrap(spearman, x, y, n_boot=500, seed=rep)
        covered += iv.low <= TRUE_SPEARMAN <= iv.high
    assert covered >= 34  # 85 % of 40


def test_vectorised_path_matches_the_generic_loop() -> None:
    x, y = _bivariate(60, seed=3)
    x = np.round(x, 1)  # ties
    groups = np.repeat([0, 1, 2], 20)
    for stat in (spearman, mae):

        def generic(a: np.ndarray, b: np.ndarray, s: Stat = stat) -> float:
            return s(a, b)  # not the function itself: bootstrap loops over the resamples

        fast = bootstrap(stat, x, y, groups=groups, n_boot=200, seed=5)
        slow = bootstrap(generic, x, y, groups=groups, n_boot=200, seed=5)
        assert fast == pytest.approx(slow, abs=1e-12)


def test_perfect_and_reversed_ranking() -> None:
    x = np.linspace(0.0, 1.0, 50)
    iv = bootstrap(spearman, x, x**2, n_boot=300)
    assert iv.estimate == pytest.approx(1.0)
    assert iv.low > 0.999 and iv.high == pytest.approx(1.0)
    assert bootstrap(spearman, x, -x, n_boot=300).estimate == pytest.approx(-1.0)
    assert bootstrap(mae, x, x, n_boot=100) == Interval(0.0, 0.0, 0.0)


def test_nan_resamples_are_skipped_unless_they_are_the_majority() -> None:
    pred = np.arange(100.0)

    def one_zero(p: np.ndarray, t: np.ndarray) -> float:  # NaN in ~63 % of resamples
        return float(p.mean()) if (p == 0).sum() == 1 else math.nan

    def not_one_zero(p: np.ndarray, t: np.ndarray) -> float:  # NaN in ~37 %
        return float(p.mean()) if (p == 0).sum() != 1 else math.nan

    iv = bootstrap(one_zero, pred, pred, n_boot=400)
    assert iv.estimate == pytest.approx(49.5)
    assert math.isnan(iv.low) and math.isnan(iv.high)
    iv = bootstrap(not_one_zero, pred, pred, n_boot=400)
    assert math.isnan(iv.estimate)
    assert 40.0 < iv.low < 49.5 < iv.high < 60.0


def test_stratified_bootstrap_keeps_group_sizes() -> None:
    groups = np.array([0] * 30 + [1] * 10)
    pred = groups.astype(float)  # pred is the group label
    seen: list[float] = []

    def share_of_group_1(p: np.ndarray, t: np.ndarray) -> float:
        seen.append(float(p.mean()))
        return float(p.mean())

    iv = bootstrap(share_of_group_1, pred, np.zeros(40), groups=groups, n_boot=50)
    assert len(seen) == 51  # the estimate, then every resample
    assert set(seen) == {0.25}
    assert iv == Interval(0.25, 0.25, 0.25)
    seen.clear()
    bootstrap(share_of_group_1, pred, np.zeros(40), n_boot=50)
    assert len(set(seen)) > 3  # without strata the composition varies


def test_stratified_interval_is_narrower_when_groups_differ_in_mean() -> None:
    rng = np.random.default_rng(2)
    groups = np.repeat([0, 1], 40)
    truth = groups * 1.0 + 0.05 * rng.standard_normal(80)
    pred = np.zeros(80)
    flat = bootstrap(mae, pred, truth, n_boot=500)
    strat = bootstrap(mae, pred, truth, groups=groups, n_boot=500)
    assert strat.estimate == pytest.approx(flat.estimate)
    assert strat.high - strat.low < 0.3 * (flat.high - flat.low)


def test_bootstrap_rejects_bad_input() -> None:
    with pytest.raises(InputError, match="length"):
        bootstrap(mae, np.zeros(3), np.zeros(4))
    with pytest.raises(InputError, match="groups"):
        bootstrap(mae, np.zeros(3), np.zeros(3), groups=np.zeros(2))
    with pytest.raises(InputError, match="n_boot"):
        bootstrap(mae, np.zeros(3), np.zeros(3), n_boot=0)


def test_to_scored_convention() -> None:
    pred, truth = to_scored(
        np.array([0.2, 0.3, np.nan, np.nan]),
        np.array([False, True, True, False]),
        np.array([0.1, np.inf, 0.5, 0.4]),
    )
    np.testing.assert_array_equal(pred, [0.2, 1.0, 1.0, np.nan])
    np.testing.assert_array_equal(truth, [0.1, 1.0, 0.5, 0.4])
    assert pred.dtype == truth.dtype == np.float64
    with pytest.raises(InputError, match="NaN"):
        to_scored(np.zeros(2), np.zeros(2, bool), np.array([0.1, np.nan]))
    with pytest.raises(InputError, match="length"):
        to_scored(np.zeros(2), np.zeros(3, bool), np.zeros(2))


def test_score_counts_lethal_and_unknown_places() -> None:
    pred = np.array([0.1, 0.2, 0.3, 0.4, np.nan, 0.0])
    lethal = np.array([False, False, False, False, False, True])
    truth = np.array([0.1, 0.25, 0.35, 0.5, 0.2, np.inf])
    s = score("A", "env1", pred, lethal, truth, n_boot=200)
    assert (s.n, s.n_unknown, s.n_lethal_truth, s.n_lethal_pred) == (5, 1, 1, 1)
    assert s.spearman.estimate == pytest.approx(1.0)  # the lethal place ranks top on both sides
    assert s.mae.estimate == pytest.approx((0 + 0.05 + 0.05 + 0.1 + 0) / 5)
    js = s.to_json()
    assert js["n"] == 5 and js["spearman"]["estimate"] == pytest.approx(1.0)


def _scores() -> list[PlaceScore]:
    rng = np.random.default_rng(4)
    out = []
    envs = np.repeat(["env1", "env2"], 60)
    truth = rng.uniform(0, 1, 120)
    truth[:3] = np.inf
    for method, noise in (("ARTE (ERU)", 0.1), ("Mean", 0.4)):
        pred = np.clip(
            np.where(np.isinf(truth), 1.0, truth) + noise * rng.standard_normal(120), 0, 1
        )
        pred[10:14] = np.nan
        lethal = np.zeros(120, bool)
        lethal[:2] = True
        out.append(score(method, "pooled", pred, lethal, truth, groups=envs, n_boot=200))
        for env in ("env1", "env2"):
            m = envs == env
            out.append(score(method, env, pred[m], lethal[m], truth[m], n_boot=200))
    out.append(PlaceScore("Empty", "env1", 0, 5, 0, 0, Interval(math.nan, math.nan, math.nan),
                          Interval(math.nan, math.nan, math.nan)))  # fmt: skip
    return out


def test_write_report(tmp_path: Path) -> None:
    scores = _scores()
    paths = write_report(scores, tmp_path / "rep", "Costmaps vs truth", notes=["a note", "another"])
    assert set(paths) == {"md", "json", "png"}
    md = paths["md"].read_text()
    for method in ("ARTE (ERU)", "Mean", "Empty"):
        assert f"| {method} |" in md
    s = next(s for s in scores if s.method == "Mean" and s.group == "env2")
    assert f"{s.spearman.estimate:.2f} [{s.spearman.low:.2f}, {s.spearman.high:.2f}]" in md
    assert f"{s.mae.estimate:.2f} [{s.mae.low:.2f}, {s.mae.high:.2f}]" in md
    header = next(line for line in md.splitlines() if line.startswith("| Method"))
    assert header.index("env1") < header.index("env2") < header.index("pooled")
    assert "- a note" in md and "- another" in md
    doc = json.loads(paths["json"].read_text())
    assert doc["title"] == "Costmaps vs truth" and doc["notes"] == ["a note", "another"]
    assert doc["scores"] == [s.to_json() for s in scores]
    assert doc["scores"][-1]["spearman"] == {"estimate": None, "low": None, "high": None}
    assert paths["png"].read_bytes()[:4] == b"\x89PNG"
    assert paths["png"].stat().st_size > 10_000
    assert not [p for p in paths["md"].parent.iterdir() if p.name.startswith(".")]


def test_write_report_rejects_a_file_as_folder(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        write_report(_scores()[:1], f, "t")
    with pytest.raises(InputError, match="two scores"):
        write_report(_scores()[:1] * 2, tmp_path / "d", "t")


def test_group_labels_must_be_one_per_place() -> None:
    """Both the bootstrap and `score` refuse group labels that are not one per place, and
    keep the labels of the places they keep."""
    import numpy as np
    import pytest

    from arte.core.errors import InputError
    from arte.experiments.data.scoring import score
    from arte.metrics.stats import bootstrap, kept_groups, spearman

    p = np.linspace(0.0, 1.0, 8)
    with pytest.raises(InputError, match="groups must have shape"):
        bootstrap(spearman, p, p, groups=np.zeros(7))
    with pytest.raises(InputError, match="groups must have shape"):
        score("off", "env1", p, np.zeros(8, bool), p, groups=np.zeros(9))
    keep = np.array([True, False, True, True, False, False, True, True])
    assert kept_groups(np.arange(8), keep).tolist() == [0, 2, 3, 6, 7]
    assert kept_groups(None, keep) is None
