from __future__ import annotations

import json

from typer.testing import CliRunner

from arte.core.errors import DependencyError
from tests.conftest import require_or_skip


def test_bench_pointcloud_runs_ours_and_the_reference():
    from arte.bench.pointcloud import run

    try:
        res = run(repeats=2)
    except DependencyError as e:
        require_or_skip(str(e))
    assert set(res) >= {
        "ours_ms",
        "reference_ms",
        "ratio",
        "ours_points",
        "reference_points",
        "same_points",
        "height",
        "width",
        "repeats",
    }
    assert (res["height"], res["width"]) == (16, 1024)
    assert res["ours_points"] == res["reference_points"] > 0
    assert res["same_points"] == 1
    assert res["ours_ms"] > 0 and res["reference_ms"] > 0


def test_bench_pointcloud_command():
    from arte.cli.main import app

    res = CliRunner().invoke(app, ["bench", "pointcloud", "--repeats", "1", "--json"])
    if isinstance(res.exception, DependencyError):
        require_or_skip(str(res.exception))
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["ours_points"] == out["reference_points"]
