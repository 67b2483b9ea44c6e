from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from arte.cli.main import app


@pytest.mark.slow
def test_bench_learning_reports_every_method_and_the_reference():
    res = CliRunner().invoke(app, ["bench", "learning", "--steps", "3", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert set(out["samples_per_s"]) == {"ft", "er", "mir", "eru"}
    assert out["reference_er_samples_per_s"] > 0 and out["er_ratio"] > 0
    assert out["relative_to_er"]["er"] == 1.0
