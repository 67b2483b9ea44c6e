"""`arte sim preview` and `arte sim check`."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from arte.cli.main import app

pytestmark = pytest.mark.sim


def test_preview_writes_png(tmp_path) -> None:
    out = tmp_path / "preview.png"
    res = CliRunner().invoke(
        app, ["sim", "preview", "--env", "env2", "--condition", "online", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_check_json_reports_rates() -> None:
    res = CliRunner().invoke(app, ["sim", "check", "--env", "env1", "--seconds", "2", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["real_time_factor"] > 0
    assert data["imu_hz"] == pytest.approx(200.0, rel=0.01)
    assert data["lidar_hz"] == pytest.approx(10.0, rel=0.1)
    assert data["ratio_to_reference"] > 0


def test_unknown_env_is_a_clean_error() -> None:
    res = CliRunner().invoke(app, ["sim", "check", "--env", "env7", "--seconds", "1"])
    assert res.exit_code == 2
    assert "env1, env2, env3" in res.output


def test_recording_onto_an_existing_bag_names_the_flag_and_keeps_the_bag(tmp_path) -> None:
    # it used to say "pass overwrite=True", the API's keyword, after building the world
    bag = tmp_path / "old.mcap"
    bag.write_bytes(b"an earlier recording")
    res = CliRunner().invoke(app, ["sim", "record", "--out", str(bag), "--seconds", "1"])
    assert res.exit_code == 2
    assert "--overwrite" in res.output and "overwrite=True" not in res.output
    assert bag.read_bytes() == b"an earlier recording"
