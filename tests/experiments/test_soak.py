"""The soak runner: a short run in the default suite, the 10-minute one behind `slow`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

from arte.experiments.soak import SoakRow, growth_per_hour, soak, write_soak


def test_growth_is_the_least_squares_slope_after_warmup() -> None:
    rows = [SoakRow(m, 0, 100 + 2.0 * m / 60 + (50 if m < 5 else 0), 40 - m / 60, 1, 9, 0, 0, 1,
                    0, 1, 10)
            for m in range(0, 31, 3)]  # fmt: skip
    assert growth_per_hour(rows, warmup_min=5) == pytest.approx(2.0)
    assert growth_per_hour(rows, warmup_min=5, what="heap_in_use_mb") == pytest.approx(-1.0)
    assert math.isnan(growth_per_hour(rows[:1], warmup_min=5))


def test_a_short_soak_reports_and_writes(tmp_path: Path) -> None:
    res = soak("env2", minutes=0.5, method="mean", every_s=10.0, warmup_min=0.0, cache_dir=tmp_path)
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
    """Issue 9's soak target, on 10 simulated minutes of ERU (BENCHMARKS.md has the 60)."""
    res = soak("env2", minutes=10.0, method="eru", every_s=60.0, warmup_min=5.0)
    after = [r for r in res.rows if r.sim_min >= 5.0]
    assert max(r.rss_mb for r in after) - after[0].rss_mb <= 2.0
    rates = [r.samples_per_s for r in after]
    assert min(rates) >= 0.6 * max(rates)
