from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from arte.cli.main import app


@pytest.mark.slow
def test_bench_planner_reports_rrtx_and_the_grid_reference():
    res = CliRunner().invoke(
        app, ["bench", "planner", "--changes", "2", "--solve-s", "0.5", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["grid_cost"] > 0 and out["grid_ms"] > 0
    assert 0.5 < out["ratio_final"] < 2.0
    assert out["replan_on_p95_ms"] > 0 and out["replan_off_p95_ms"] > 0
    assert out["first_solve_samples"] == 4000
    assert out["first_solve_ratio"] <= 1.05 and out["first_solve_s"] > 0
    assert math.isfinite(out["first_solve_cold_ratio"]) and out["table2"] == {}


def test_first_solve_samples_are_the_closed_loops():
    from arte.bench.planner import FIRST_SOLVE_SAMPLES
    from arte.runners.episode import NavigateConfig

    assert NavigateConfig().navigator.initial_samples == FIRST_SOLVE_SAMPLES


def _saved_map(path, yaw: float) -> None:
    """A Table II maps/<key>.npz: a planner costmap in an odom frame rotated by `yaw` and
    shifted from the world's; start and goal in the world frame."""
    import math

    import numpy as np

    from arte.bench.planner import synthetic_costmap
    from arte.core.costmap import write_costmaps

    cm = synthetic_costmap(seed=2, cells=200, resolution_m=0.1)  # 20 m, centred on 0
    o2w = np.array([5.0, -3.0, yaw])
    c, s = math.cos(yaw), math.sin(yaw)
    ends_odom = np.array([[-8.5, -8.5], [8.5, 8.5]])
    ends_world = ends_odom @ np.array([[c, s], [-s, c]]) + o2w[:2]
    write_costmaps(
        path,
        {"planner": cm},
        odom_to_world=o2w,
        start_xy=ends_world[0],
        goal_xy=ends_world[1],
    )


def test_first_solve_on_saved_maps_reads_them_in_the_odom_frame(tmp_path):
    import numpy as np

    from arte.bench.planner import summarise_first_solves, table2_maps_first_solve

    _saved_map(tmp_path / "envA-off-t0-T120.npz", 0.3)
    _saved_map(tmp_path / "envB-off-t0-T120.npz", -1.2)
    np.savez_compressed(tmp_path / "envB-junk.npz", x=np.zeros(3))  # no planner map: skipped
    rows = table2_maps_first_solve(tmp_path, samples=1500)
    assert [r.key for r in rows] == ["envA-off-t0-T120", "envB-off-t0-T120"]
    for r in rows:
        assert r.grid_cost > 17.0 * 2**0.5  # at least the straight line's length
        assert 0.9 < r.ratio <= 1.05
        assert r.seconds > 0 and np.isfinite(r.cold_ratio)
    summary = summarise_first_solves(rows)
    assert set(summary) == {"envA", "envB", "all"}
    assert summary["all"]["maps"] == 2 and summary["all"]["within_1_05"] == 2
    assert summary["all"]["ratio_worst"] == max(r.ratio for r in rows)
