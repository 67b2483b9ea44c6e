"""The main demo end to end, on a small budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("mujoco")

from arte.cli.main import app


def test_demo_runs_end_to_end_and_writes_its_report(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        app,
        ["demo", "--out", str(tmp_path), "--offline-samples", "40", "--online-samples", "20",
         "--places", "10", "--cache", str(tmp_path / "cache")],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["offline_samples"] == 40
    assert report["online_samples"] >= 20
    assert report["learning_steps"] >= 2
    for name in ("costmaps.png", "learning_curve.png", "truth.png", "scores.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG", name
    md = (tmp_path / "report.md").read_text()
    assert "| eru |" in md and "[" in md  # the scorer's table, with intervals
    assert set(report["scores"]) == {"off", "eru", "mean"}
    for s in report["scores"].values():
        assert s["n"] + s["n_unknown"] == 10  # every place scored or counted


def test_offline_then_run_commands(tmp_path: Path) -> None:
    runner = CliRunner()
    off = tmp_path / "off.pt"
    res = runner.invoke(app, ["offline", "--env", "env1", "--samples", "30", "--out", str(off)])
    assert res.exit_code == 0, res.output
    state = tmp_path / "state.pt"
    res = runner.invoke(
        app,
        ["run", "--offline", str(off), "--env", "env1", "--method", "er", "--samples", "12",
         "--state", str(state)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "12 samples" in res.output
    from arte.pipeline import Arte, ArteConfig, load_offline

    arte = Arte(ArteConfig(method="er"), load_offline(off))
    arte.load(state)  # the state written by `arte run` resumes
    assert arte.samples_seen == 12 and arte.map is not None
    res = runner.invoke(app, ["run", "--offline", str(tmp_path / "nope.pt")])
    assert res.exit_code != 0
    assert "no such Off model file" in str(res.exception)
