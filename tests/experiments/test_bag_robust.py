"""`arte bag process` with a day of data at stake: a pose glitch is a counted drop, a run that
stops (an error, Ctrl-C, SIGTERM, a damaged bag) leaves a "partial" summary and what it did,
an earlier run's --out is refused or replaced, every drop is in summary.json and printed, a
run without samples exits 3, repeated warnings are collapsed. Issue 31's cases (--overwrite
with a bad argument, flipped bits, clock segments, odometry outliers, duplicates) are in
test_bag_salvage.py. Real bags on tmp_path (tests/experiments/_stream_bag.py)."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from arte.cli.main import app
from arte.core.errors import InputError
from arte.core.types import Pose
from arte.runners.bag_run import (
    EXIT_INTERRUPTED,
    EXIT_NO_SAMPLES,
    EXIT_OK,
    EXIT_PARTIAL,
    run_bag,
)
from arte.runners.observer import each_cycle
from tests.experiments._stream_bag import CONFIG, T0, write_stream_bag


@pytest.fixture(scope="module")
def clean_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_stream_bag(tmp_path_factory.mktemp("bags") / "clean.bag")


def _summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def _cli(*args: str) -> Any:
    return CliRunner().invoke(app, ["bag", "process", *args, "--method", "mean"])


def test_a_clean_run_is_complete_and_exits_0(clean_bag: Path, tmp_path: Path) -> None:
    run, code, paths = run_bag(clean_bag, tmp_path / "out", config=CONFIG)
    s = _summary(tmp_path / "out")
    assert code == EXIT_OK and s["status"] == "complete" and s["reason"] is None
    assert s["damage"] is None and s["samples"] == run.arte.samples_seen > 10  # type: ignore[union-attr]
    assert "stream" not in s["drops"]  # scans in the odom frame need no extrinsic
    assert set(paths) == {"dataset", "state", "summary"}


def test_one_pose_at_2e7_m_is_dropped_and_counted_not_the_end(tmp_path: Path) -> None:
    def glitch(k: int, p: Pose) -> Pose:
        return (
            Pose((2e7, p.position[1], p.position[2]), p.orientation, p.stamp_s) if k == 150 else p
        )

    bag = write_stream_bag(tmp_path / "glitch.bag", pose_edit=glitch)
    res = _cli(str(bag), "--out", str(tmp_path / "out"))
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "out")
    assert s["status"] == "complete"
    assert s["drops"]["loop"]["pose_out_of_range"] == 1
    assert s["samples"] > 10 and s["cycles"] == 80  # every scan of the 8 s ran
    assert "pose_out_of_range 1" in res.output


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm", "arte-error"])
def test_a_stopped_run_leaves_a_partial_summary_and_what_it_did(
    clean_bag: Path, tmp_path: Path, how: str
) -> None:
    out = tmp_path / "out"

    def stop(c: object, res: object, arte: Any) -> None:
        if arte.scans == 50:
            if how == "ctrl-c":
                raise KeyboardInterrupt
            if how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)
            raise InputError("a sensor fault")

    run, code, _ = run_bag(
        clean_bag, out, config=CONFIG, snapshot_every_s=1.0, observers=[each_cycle(stop)]
    )
    s = _summary(out)
    assert s["status"] == "partial"
    want = {"ctrl-c": (EXIT_INTERRUPTED, "SIGINT"), "sigterm": (143, "SIGTERM")}
    code_want, word = want.get(how, (EXIT_PARTIAL, "InputError"))
    assert code == code_want and word in s["reason"], s["reason"]
    assert s["scans"] == 50 and 0 < s["cycles"] < 80
    assert 0 < s["samples"] < 24
    data = np.load(out / "dataset.npz")
    assert len(data["cost"]) == s["samples"] == run.arte.samples_seen  # type: ignore[union-attr]
    assert (out / "state.pt").is_file()
    snaps = sorted((out / "costmaps").glob("*.npz"))
    assert snaps and s["snapshots"][-1] == pytest.approx(float(np.load(snaps[-1])["stamp_s"]))


def test_a_bug_mid_run_is_raised_after_the_partial_run_is_saved(
    clean_bag: Path, tmp_path: Path
) -> None:
    def bug(c: object, res: object, arte: Any) -> None:
        if arte.scans == 30:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run_bag(clean_bag, tmp_path / "out", config=CONFIG, observers=[each_cycle(bug)])
    s = _summary(tmp_path / "out")
    assert s["status"] == "partial" and "RuntimeError" in s["reason"] and s["scans"] == 30


def test_an_out_with_an_earlier_run_is_refused_or_cleared(clean_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert _cli(str(clean_bag), "--out", str(out), "--snapshot-every", "1").exit_code == 0
    stale = out / "costmaps" / "costmap_0000000001_00.npz"
    stale.write_bytes(b"from an older run")
    keep = out / "notes.txt"  # not ours: never removed
    keep.write_text("mine")
    before = (out / "summary.json").read_text()
    res = _cli(str(clean_bag), "--out", str(out))
    assert res.exit_code == 2
    assert str(out) in res.output and "--overwrite" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert (out / "summary.json").read_text() == before and stale.exists()
    res = _cli(str(clean_bag), "--out", str(out), "--overwrite")
    assert res.exit_code == 0, res.output
    assert not stale.exists() and keep.read_text() == "mine"
    assert _summary(out)["status"] == "complete"


@pytest.mark.parametrize(
    ("name", "kw", "drop"),
    [
        ("imu_1hz", {"imu_every": 400}, "drop_imu_gap"),
        ("nan_scans", {"nan_scans": True}, "drop_no_map"),
    ],
)
def test_a_run_without_samples_exits_3_and_says_why(
    tmp_path: Path, name: str, kw: dict[str, Any], drop: str
) -> None:
    bag = write_stream_bag(tmp_path / f"{name}.bag", **kw)
    out = tmp_path / "out"
    res = _cli(str(bag), "--out", str(out))
    assert res.exit_code == EXIT_NO_SAMPLES, res.output
    s = _summary(out)
    assert s["status"] == "complete" and s["samples"] == 0
    assert s["drops"]["windows"][drop] > 0, s["drops"]
    lines = [ln for ln in res.output.splitlines() if ln.startswith("0 samples")]
    assert len(lines) == 1 and f"windows:{drop}" in lines[0]
    assert drop in res.output.split("\n0 samples:")[0]  # the drops are printed before it too


def test_repeated_relocalisations_are_followed_and_their_warnings_collapsed(
    tmp_path: Path,
) -> None:
    # the odom frame moves by 50 m and back every second: 7 relocalisations, each a pose jump
    bag = write_stream_bag(tmp_path / "reloc.bag", offset=lambda t: 50.0 * (int(t) % 2))
    res = _cli(str(bag), "--out", str(tmp_path / "out"))
    s = _summary(tmp_path / "out")
    resets = s["drops"]["loop"]["reset_pose"]
    assert resets == 7
    assert f"reset_pose {resets:,}" in res.output
    jumps = [ln for ln in res.output.splitlines() if ln.startswith("pose jump:")]
    assert len(jumps) == 3
    assert f"... and {resets - 3:,} more warnings like: pose jump" in res.output
    assert sum(s["warnings"].values()) >= resets


@pytest.mark.parametrize("name", ["run.bag", "run.mcap", "run.db3"])
def test_a_cut_bag_is_processed_up_to_the_cut(tmp_path: Path, name: str) -> None:
    whole = write_stream_bag(tmp_path / name)
    data = whole.read_bytes()
    cut = tmp_path / f"cut_{name}"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    out = tmp_path / "out"
    res = _cli(str(cut), "--out", str(out))
    assert res.exit_code == EXIT_PARTIAL, res.output
    s = _summary(out)
    assert s["status"] == "partial" and s["damage"] is not None
    hint = {"run.bag": "rosbag reindex", "run.mcap": "mcap recover", "run.db3": "sqlite3"}[name]
    assert hint in s["damage"]["hint"] and hint in res.output
    assert "damaged" in s["reason"] and s["damage"]["messages_read"] > 0
    last = s["damage"]["last_time_ns"] / 1e9 - T0
    assert 3.0 < last < 8.0  # the messages before the cut were read, none after it
    assert s["samples"] > 5  # and used
    if name != "run.db3":
        assert 0 < s["damage"]["offset"] < len(data)
    info = CliRunner().invoke(app, ["bag", "info", str(cut)])
    assert info.exit_code == 0 and "damaged" in info.output and hint in info.output
    assert "Traceback" not in info.output
