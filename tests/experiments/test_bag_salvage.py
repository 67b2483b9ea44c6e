"""`arte bag process` on bags that went wrong in the ways issue 31 lists: --overwrite with a bad
argument leaves the earlier run as it was (and a replaced run is kept aside until the new one
has saved its summary); a flipped bit in an MCAP chunk costs that chunk, not the rest of the
bag; flipped bytes in a ROS1 or db3 bag (no checksums) are dropped by the value checks; a
clock that went back splits the bag into segments; an odometry outlier is dropped, a real
relocalisation followed; duplicated scans are dropped; summary.json is strict JSON. Real bags
on tmp_path (tests/experiments/_stream_bag.py), written by rosbags' writers."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from arte.cli.main import app
from arte.core.types import Pose
from arte.io.bags import bag_info, iter_messages
from arte.runners.bag_run import EXIT_OK, EXIT_PARTIAL, EXIT_USAGE, run_bag
from arte.runners.observer import each_cycle
from tests.experiments._stream_bag import CONFIG, T0, write_stream_bag


@pytest.fixture(scope="module")
def clean_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_stream_bag(tmp_path_factory.mktemp("bags") / "clean.bag")


@pytest.fixture(scope="module")
def clean_run(clean_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("clean") / "out"
    _, code, _ = run_bag(clean_bag, out, config=CONFIG)
    assert code == EXIT_OK
    return json.loads((out / "summary.json").read_text())


def _strict(text: str) -> dict[str, Any]:
    """JSON as the standard has it: NaN and Infinity refused."""

    def refuse(name: str) -> None:
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _summary(out: Path) -> dict[str, Any]:
    return _strict((out / "summary.json").read_text())


def _cli(*args: str, method: str = "mean") -> Any:
    return CliRunner().invoke(app, ["bag", "process", *args, "--method", method])


def _tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under `folder` (hidden ones too) with its bytes (None for a folder)."""
    return {
        str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes())
        for p in sorted(folder.rglob("*"))
    }


# --------------------------------------------------------------------------- 1. --overwrite


@pytest.mark.parametrize("bad", ["bag path", "config", "offline", "topic"])
def test_overwrite_with_a_bad_argument_leaves_the_earlier_run_intact(
    clean_bag: Path, tmp_path: Path, bad: str
) -> None:
    out = tmp_path / "out"
    assert _cli(str(clean_bag), "--out", str(out), "--snapshot-every", "2").exit_code == 0
    before = _tree(out)
    assert "summary.json" in before and any(k.startswith("costmaps/") for k in before)
    args = [str(clean_bag), "--out", str(out), "--overwrite"]
    method = "mean"
    if bad == "bag path":
        args[0] = str(clean_bag.with_name("clena.bag"))
    elif bad == "config":
        cfg = tmp_path / "bad.yaml"
        cfg.write_text("arte: {method: [\n")  # not YAML
        args += ["--config", str(cfg)]
    elif bad == "offline":
        method = "eru"  # needs --offline, none given
    else:
        args += ["--points", "/velodyne_points"]
    res = _cli(*args, method=method)
    assert res.exit_code == EXIT_USAGE, res.output
    assert _tree(out) == before  # byte for byte, and nothing new (no .replaced-*, no folder)


def test_overwrite_keeps_the_earlier_run_aside_until_the_new_summary(
    clean_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    run_bag(clean_bag, out, config=CONFIG, snapshot_every_s=2.0)
    old = (out / "summary.json").read_bytes()
    seen: list[list[Path]] = []

    def look(c: object, res: object, arte: Any) -> None:
        if arte.scans == 10:
            seen.append(sorted(out.glob(".replaced-*")))

    _, code, _ = run_bag(
        clean_bag, out, config=CONFIG, overwrite=True, observers=[each_cycle(look)]
    )
    assert code == EXIT_OK
    (aside,) = seen[0]  # during the run the earlier one is kept aside, whole
    assert aside.name.startswith(".replaced-")
    assert not list(out.glob(".replaced-*"))  # and removed once the new summary is written
    assert (out / "summary.json").read_bytes() != old
    assert _summary(out)["status"] == "complete"


def test_overwrite_restores_the_earlier_run_if_the_new_one_cannot_save(
    clean_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    run_bag(clean_bag, out, config=CONFIG, snapshot_every_s=2.0)
    before = _tree(out)

    def block(c: object, res: object, arte: Any) -> None:
        if arte.scans == 20:  # the new summary cannot be written: a folder in its place
            (out / "summary.json").unlink()
            (out / "summary.json").mkdir()
            (out / "summary.json" / "x").write_text("in the way")

    with pytest.raises(OSError):
        run_bag(clean_bag, out, config=CONFIG, overwrite=True, observers=[each_cycle(block)])
    assert _tree(out) == before


# --------------------------------------------------------------------------- 2. flipped bits


def _mcap_chunks(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, records start, records size) of each MCAP chunk, in file order."""
    out, pos = [], 8
    while pos < len(data):
        op = data[pos]
        (n,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            (clen,) = struct.unpack_from("<I", data, pos + 9 + 28)
            (size,) = struct.unpack_from("<Q", data, pos + 9 + 28 + 4 + clen)
            out.append((pos, pos + 9 + 28 + 4 + clen + 8, size))
        if op == 0x0F:
            break
        pos += 9 + n
    return out


def test_a_flipped_bit_in_the_first_mcap_chunk_costs_that_chunk_only(tmp_path: Path) -> None:
    whole = write_stream_bag(tmp_path / "run.mcap")
    data = bytearray(whole.read_bytes())
    chunks = _mcap_chunks(bytes(data))
    assert len(chunks) >= 5
    off, start, size = chunks[0]
    data[start + size // 2] ^= 0x10
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    total = bag_info(whole).message_count
    out = tmp_path / "out"
    res = _cli(str(bad), "--out", str(out))
    assert res.exit_code == EXIT_PARTIAL, res.output
    s = _summary(out)
    assert s["status"] == "partial" and "skipped" in s["reason"], s["reason"]
    d = s["damage"]
    assert d["skipped_chunks"] == 1 and d["offset"] == off
    (span,) = d["lost_spans"]  # the chunk's span of log time, from its index
    assert d["lost_s"] == pytest.approx(span[1] - span[0]) and 0.0 < d["lost_s"] < 4.0
    assert abs(span[0] - T0) < 0.1
    in_span = sum(
        1 for m in iter_messages(whole) if span[0] <= m.log_time_ns / 1e9 <= span[1] + 1e-9
    )
    read = sum(s["messages"].values())
    assert total - in_span <= read < total  # the chunk's messages lost, the others read
    assert read > total // 2
    assert s["samples"] > 10 and "skipped" in res.output


@pytest.mark.parametrize("name", ["run.bag", "run.db3"])
def test_flipped_bytes_without_checksums_are_dropped_by_the_value_checks(
    tmp_path: Path, name: str
) -> None:
    whole = write_stream_bag(tmp_path / name)
    data = bytearray(whole.read_bytes())
    rng = np.random.default_rng(31)
    lo = len(data) // 10
    for pos in rng.integers(lo, len(data) - lo, 400):
        data[int(pos)] ^= 1 << int(rng.integers(0, 8))
    bad = tmp_path / f"flip_{name}"
    bad.write_bytes(bytes(data))
    out = tmp_path / "out"
    res = _cli(str(bad), "--out", str(out))
    assert res.exception is None or isinstance(res.exception, SystemExit), res.output
    assert res.exit_code in (0, 3, 4, 2), res.output
    if res.exit_code != 2:  # a flip in the bag's own index may make it unreadable: exit 2
        s = _summary(out)
        assert s["status"] in ("complete", "partial") and s["cycles"] > 0
        data_out = np.load(out / "dataset.npz")
        assert np.isfinite(data_out["cost"]).all() and np.isfinite(data_out["patch"]).all()


# --------------------------------------------------------------------------- 3. clock jumps


def test_a_clock_jump_back_splits_the_bag_into_segments(clean_bag: Path, tmp_path: Path) -> None:
    from arte.runners.record import damage_bag

    t0 = bag_info(clean_bag).start_ns / 1e9
    back = tmp_path / "back.bag"
    damage_bag(clean_bag, back, clock_jump_at_s=t0 + 4.0, jump_s=-3.0)
    cut = tmp_path / "cut.bag"
    damage_bag(clean_bag, cut, gap=(t0 + 4.0, t0 + 100.0))
    res_cut = _cli(str(cut), "--out", str(tmp_path / "cut"))
    res = _cli(str(back), "--out", str(tmp_path / "back"))
    assert res.exit_code == EXIT_OK, res.output
    s, c = _summary(tmp_path / "back"), _summary(tmp_path / "cut")
    assert res_cut.exit_code == EXIT_OK and c["samples"] >= 5
    assert s["samples"] >= c["samples"]
    assert s["segments"] == 2 and len(s["clock_jumps"]) == 1
    jump = s["clock_jumps"][0]
    assert jump["step_s"] == pytest.approx(-3.0, abs=0.2)
    assert s["drops"]["loop"].get("reset_pose", 0) == 0  # no interleaved timelines
    assert s["time_resets"] == {"clock": 1}  # the pipeline reset once, between the segments


# --------------------------------------------------------------------------- 4. odometry


def test_one_odometry_outlier_inside_the_bounds_is_dropped_not_followed(
    tmp_path: Path, clean_run: dict[str, Any]
) -> None:
    def outlier(k: int, p: Pose) -> Pose:
        return (
            Pose((5e6, p.position[1], p.position[2]), p.orientation, p.stamp_s) if k == 150 else p
        )

    bag = write_stream_bag(tmp_path / "outlier.bag", pose_edit=outlier)
    out = tmp_path / "out"
    res = _cli(str(bag), "--out", str(out))
    assert res.exit_code == EXIT_OK, res.output
    s = _summary(out)
    assert s["drops"]["messages"]["odom_outlier"] == 1
    assert s["time_resets"] == {}  # the map was not reset
    assert s["samples"] >= clean_run["samples"] - 1 and s["cycles"] == 80
    assert "odom_outlier 1" in res.output


def test_a_real_relocalisation_is_followed_after_a_few_poses(tmp_path: Path) -> None:
    bag = write_stream_bag(tmp_path / "reloc.bag", offset=lambda t: 50.0 if t >= 3.0 else 0.0)
    out = tmp_path / "out"
    res = _cli(str(bag), "--out", str(out))
    assert res.exit_code == EXIT_OK, res.output
    s = _summary(out)
    from arte.io.stream import RELOCALISE_AFTER

    assert s["drops"]["messages"]["odom_outlier"] == RELOCALISE_AFTER
    assert s["time_resets"] == {"pose": 1}  # followed, one reset
    assert s["scans"] >= 75 and s["samples"] > 5


# --------------------------------------------------------------------------- 5. minor


def test_duplicated_scans_are_dropped_and_counted(
    tmp_path: Path, clean_run: dict[str, Any]
) -> None:
    bag = write_stream_bag(tmp_path / "dup.bag", duplicate_every=10)
    out = tmp_path / "out"
    res = _cli(str(bag), "--out", str(out))
    assert res.exit_code == EXIT_OK, res.output
    s = _summary(out)
    assert s["drops"]["stream"]["duplicate_scan"] == 8
    assert s["scans"] == clean_run["scans"] and s["cycles"] == clean_run["cycles"]


def test_summary_json_is_strict_json_before_any_cycle(clean_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first: list[str] = []

    def read(c: object, res: object, arte: Any) -> None:
        if not first:
            first.append((out / "summary.json").read_text())  # the "running" one

    run_bag(clean_bag, out, config=CONFIG, observers=[each_cycle(read)])
    running = _strict(first[0])
    assert running["status"] == "running" and running["cycles"] == 0
    assert running["cycle_ms"] == {"p50": None, "p95": None}
    assert not math.isnan(_summary(out)["cycle_ms"]["p95"])


def test_an_imu_sample_of_absurd_size_is_dropped_and_counted(
    clean_bag: Path, tmp_path: Path
) -> None:
    from arte.io.bags import BagMessage, copy_bag

    seen = [0]

    def garble(m: BagMessage) -> BagMessage:
        if m.topic.endswith("imu/data"):
            seen[0] += 1
            if seen[0] == 1000:  # what a flipped exponent bit makes of a float64: finite, huge
                m.msg.linear_acceleration.z = 1e30  # type: ignore[attr-defined]
        return m

    bag = tmp_path / "imu.bag"
    copy_bag(clean_bag, bag, garble)
    out = tmp_path / "out"
    res = _cli(str(bag), "--out", str(out))
    assert res.exit_code == EXIT_OK, res.output
    s = _summary(out)
    assert s["drops"]["messages"]["imu_out_of_range"] == 1
    cost = np.load(out / "dataset.npz")["cost"]
    assert len(cost) == s["samples"] > 10 and (cost < 1e3).all()
