"""The soak runner: a short run in the default suite, the 10-minute one behind `slow`."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from arte.core.errors import InputError
from arte.runners.soak import (
    SoakResult,
    SoakRow,
    growth_fit,
    growth_per_hour,
    soak,
    t975,
    update_fit,
    verdict_line,
    write_soak,
)


def _row(m: float, rss: float) -> SoakRow:
    return SoakRow(m, 0, rss, 40.0, 1.0, 9, 0, 0, 1.0, 0, 1, 10.0)


def test_growth_is_the_least_squares_slope_after_warmup() -> None:
    rows = [SoakRow(m, 0, 100 + 2.0 * m / 60 + (50 if m < 5 else 0), 40 - m / 60, 1, 9, 0, 0, 1,
                    0, 1, 10)
            for m in range(0, 31, 3)]  # fmt: skip
    assert growth_per_hour(rows, warmup_min=5) == pytest.approx(2.0)
    assert growth_per_hour(rows, warmup_min=5, what="heap_in_use_mb") == pytest.approx(-1.0)
    assert math.isnan(growth_per_hour(rows[:1], warmup_min=5))


def test_the_interval_covers_the_slope_and_shrinks_to_it_without_noise() -> None:
    rng = np.random.default_rng(0)
    rows = [_row(m, 700 + 0.5 * m / 60 + rng.normal(0, 0.05) + (9 if m < 20 else 0))
            for m in range(0, 91)]  # fmt: skip
    slope, lo, hi = growth_fit(rows, warmup_min=20)
    assert slope == pytest.approx(growth_per_hour(rows, warmup_min=20))
    assert lo < slope < hi and lo < 0.5 < hi and hi - lo < 0.5
    exact = growth_fit([_row(m, 700 + 2 * m / 60) for m in range(20, 40)], warmup_min=20)
    assert exact == pytest.approx((2.0, 2.0, 2.0))
    assert math.isnan(growth_fit(rows[:2], warmup_min=0)[1])  # two rows: a slope, no interval
    assert all(math.isnan(x) for x in growth_fit(rows[:19], warmup_min=20))


def test_the_verdict_compares_the_slope_with_the_bound() -> None:
    res = SoakResult("env2", "eru", 90, warmup_min=20, max_growth_mb_per_h=1.0)
    res.rows = [_row(m, 700 + 0.8 * m / 60) for m in range(0, 91, 5)]
    assert update_fit(res).passed is True and "PASS" in verdict_line(res)
    res.rows = [_row(m, 700 + 1.5 * m / 60) for m in range(0, 91, 5)]
    assert update_fit(res).passed is False and "FAIL" in verdict_line(res)
    res.rows = res.rows[:4]  # nothing after the warm-up yet
    assert update_fit(res).passed is None and "none yet" in verdict_line(res)
    with pytest.raises(InputError, match="warmup_min"):
        soak("env2", minutes=1, warmup_min=-1)


def test_a_short_soak_reports_and_writes(tmp_path: Path) -> None:
    seen: list[str] = []

    def progress(row: SoakRow) -> None:  # the tables are on disk before the run ends
        seen.append((tmp_path / "out" / "soak.md").read_text())
        assert json.loads((tmp_path / "out" / "soak.json").read_text())["rows"][-1] == asdict(row)

    res = soak("env2", minutes=0.5, method="mean", every_s=10.0, warmup_min=0.0, cache_dir=tmp_path,
               progress=progress, out=tmp_path / "out")  # fmt: skip
    assert len(seen) == 3 and all("**Partial**" in md for md in seen)
    assert "**Partial**" not in (tmp_path / "out" / "soak.md").read_text() and res.complete
    assert [r.sim_min for r in res.rows] == pytest.approx([1 / 6, 1 / 3, 0.5], abs=0.01)
    assert res.rows[-1].samples > 30 and all(r.rss_mb > 50 for r in res.rows)
    # the C heap in use is part of RSS (glibc: measured; elsewhere NaN)
    assert all(0 < r.heap_in_use_mb < r.rss_mb or math.isnan(r.heap_in_use_mb) for r in res.rows)
    assert all(r.py_blocks > 10_000 for r in res.rows)
    assert all(r.samples_per_s > 0.5 for r in res.rows[1:])
    paths = write_soak(res, tmp_path)
    assert json.loads(paths["json"].read_text())["rows"][-1]["samples"] == res.rows[-1].samples
    assert "MiB per simulated hour" in paths["md"].read_text() and paths["png"].stat().st_size > 0


@pytest.mark.slow
def test_ten_minutes_keep_memory_flat_and_samples_steady() -> None:
    """Issue 9's soak target, on 10 simulated minutes of ERU (BENCHMARKS.md has the 90; the
    1 MiB/h verdict needs the 20-minute warm-up and 70 minutes after it)."""
    res = soak("env2", minutes=10.0, method="eru", every_s=60.0, warmup_min=5.0)
    after = [r for r in res.rows if r.sim_min >= 5.0]
    table = [(r.sim_min, r.rss_mb, r.heap_in_use_mb, r.samples_per_s) for r in res.rows]
    assert res.complete and res.warmup_min == 5.0 and len(after) == 6, table
    # rows scatter by about +-1.5 MiB with the moment of the last heap trim (Arte.HEAP_TRIM_EVERY)
    assert max(r.rss_mb for r in after) - min(r.rss_mb for r in after) <= 4.0, table
    assert max(r.heap_in_use_mb for r in after) - after[0].heap_in_use_mb <= 3.0, table
    rates = [r.samples_per_s for r in after]
    assert min(rates) >= 0.6 * max(rates), table


def test_t975_matches_students_t_without_scipy_in_the_run() -> None:
    stats = pytest.importorskip("scipy.stats")
    for dof in (1, 2, 5, 6, 7, 10, 30, 68, 500):
        assert t975(dof) == pytest.approx(stats.t.ppf(0.975, dof), abs=1e-4)
    with pytest.raises(InputError, match="dof"):
        t975(0)
