"""The statistics the studies share: a metric over runs and paired differences."""

from __future__ import annotations

import math

import numpy as np

from arte.metrics.stats import (
    differences,
    finite_mean,
    mean_std,
    paired_summary,
    paired_table,
    pooled_lines,
    standard_error,
    summary,
)


def test_summary_leaves_out_what_is_not_finite_and_scales_first():
    assert summary([0.1, math.nan, 0.3], scale=100.0) == {
        "mean": 20.0,
        "std": float(np.std([10.0, 30.0], ddof=1)),
        "n": 2,
    }
    one = summary([1.0])
    assert one["n"] == 1 and one["mean"] == 1.0 and math.isnan(one["std"])
    assert math.isnan(summary([math.inf])["mean"]) and summary([])["n"] == 0


def test_mean_std_text():
    assert mean_std([1.0, 3.0], ".1f", expected=2) == "2.0 (1.4)"
    assert mean_std([1.0, math.nan], ".1f", expected=2) == "1.0 (–) n=1"
    assert mean_std([], ".1f", expected=2) == "—"


def test_finite_mean():
    assert finite_mean([1.0, math.nan, 2.0]) == 1.5
    assert math.isnan(finite_mean([math.nan]))


def test_paired_differences_leave_out_missing_and_non_finite_pairs():
    values = {
        ("c", 0, "new"): 3.0,
        ("c", 0, "old"): 1.0,
        ("c", 1, "new"): 2.0,  # no old
        ("c", 2, "new"): math.nan,
        ("c", 2, "old"): 1.0,
        ("c", 3, "new"): 1.0,
        ("c", 3, "old"): 2.0,
    }
    d = differences(values, "c", "new", "old", [0, 1, 2, 3])
    assert d == [2.0, -1.0]
    assert paired_summary(d) == {
        "diffs": [2.0, -1.0],
        "mean": 0.5,
        "se": standard_error(d),
        "n": 2,
    }
    assert math.isnan(paired_summary([])["mean"]) and math.isnan(standard_error([1.0]))
    rows, every = paired_table(values, "new", ["old"], ["c"], [0, 1, 2, 3], with_se=True)
    assert rows[0] == "| cell | NEW − OLD |" and rows[2].startswith("| c | +0.50 ± ")
    assert pooled_lines(every, "new", "points")[0].endswith(
        "NEW higher in 1, lower in 1, equal in 0."
    )
