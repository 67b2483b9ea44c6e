from __future__ import annotations

import json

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
