"""The main demo end to end, on a small budget: two tours, two drives, the report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("mujoco")

from arte.cli.main import app


def test_demo_drives_off_and_arte_and_writes_its_report(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    res = CliRunner().invoke(
        app,
        ["demo", "--out", str(out), "--samples", "20", "--max-time", "10", "--places", "10",
         "--cache", str(tmp_path / "cache")],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    report = json.loads((out / "report.json").read_text())
    assert set(report["runs"]) == {"off", "eru"} and report["samples"] == 20
    off, eru = report["runs"]["off"], report["runs"]["eru"]
    assert off["learning_steps"] == 0  # Off stays frozen
    assert eru["learning_steps"] >= 2  # 20 online samples in batches of 10, then the drive's
    for run in (off, eru):
        assert 0 < run["time_s"] <= 10.0 + 0.1  # a drive ends at the first control step past it
        assert run["success"] or run["reason"] in ("timeout", "stuck", "flipped", "left_world")
        for metric in ("max", "top1", "top5"):
            for c in ("z", "roll", "pitch", "yaw"):
                assert math.isfinite(run["pmi"][metric][c]) and run["pmi"][metric][c] >= 0
        for which in ("final", "planner"):
            cm = run["costmap"][which]
            assert cm["n"] + cm["n_unknown"] == 10  # every place scored or counted
    assert (out / "fig5_env1.png").read_bytes()[:4] == b"\x89PNG"
    md = (out / "report.md").read_text()
    assert "| PMI-abs-Top5% z |" in md and "| Off | final model" in md and "[" in md
    # the story: do the routes and the PMI differ, with each ride's interval
    assert "**Do the routes differ?**" in md and "| band driven" in md
    # why, from the measurement: each method's band, its map's prices and the functional
    for run in (off, eru):
        rc = run["route_costs"]
        assert {"driven", "road", "optimum", "optimum_band"} <= set(rc)
        assert rc["driven"] > 0 and rc["road"] > 0
        assert f"{run['label']} drove " in md
    assert "∫ (1 + w·c) ds of the driven path" in md and "the optimum keeps to" in md
    for run in (off, eru):
        est, lo, hi = run["pmi_interval"]["top5_z"]
        assert lo <= est <= hi and math.isclose(est, run["pmi"]["top5"]["z"], rel_tol=1e-9)
    assert "**Does the PMI differ?**" in md
    # the run records are the study's (runs/<key>.json), its report beside the demo's
    assert len(list((out / "runs").glob("env1-*-t0-*-prior-tour.json"))) == 2
    # both drives started from the online tour's map, kept beside its samples
    assert len(list((tmp_path / "cache").glob("env1-online-s0-n20-*-map.npz"))) == 1
    assert "started from the map of the online tour" in md
    assert "Runs finished: 2 of 2" in (out / "table2.md").read_text()


def test_demo_refuses_places_not_a_multiple_of_ten(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["demo", "--out", str(tmp_path), "--places", "15"])
    assert res.exit_code == 2 and "multiple of 10" in res.output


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
