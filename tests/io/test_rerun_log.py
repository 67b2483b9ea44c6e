"""Rerun logs: what is logged is what the file holds (read back with Rerun's own reader), the
target is checked before anything is written, and a short closed loop logs its scans,
costmaps and trajectory."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from arte.core.costmap import Costmap
from arte.core.errors import DependencyError, InputError
from arte.core.types import GridSpec, PointCloud, Pose
from arte.io.rerun_log import LETHAL_RGBA, UNKNOWN_RGBA, RerunLog, costmap_rgba, read_rrd


def _costmap(spec: GridSpec, seed: int) -> Costmap:
    rng = np.random.default_rng(seed)
    h, w = spec.shape
    unknown = np.zeros((h, w), np.bool_)
    unknown[:, : w // 4] = True
    lethal = np.zeros((h, w), np.bool_)
    lethal[h // 2, w // 2] = True
    cost = rng.random((h, w), dtype=np.float32)
    return Costmap(spec, cost, rng.random((h, w), dtype=np.float32), lethal, unknown)


def _last_strip(path: Path, entity: str) -> list[list[float]]:
    from rerun.chunk import RrdReader

    rows: list[list[list[float]]] = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.lstrip("/") == entity:
            rb = chunk.to_record_batch()
            col = next(n for n in rb.schema.names if n.endswith(":strips"))
            rows.extend(s[0] for s in rb.column(col).to_pylist())
    return rows[-1]


def test_the_file_holds_what_was_logged(tmp_path: Path) -> None:
    target = tmp_path / "run.rrd"
    spec = GridSpec(0.1, (20, 30), (-1.0, -1.5))
    rng = np.random.default_rng(0)
    with RerunLog(target, recording_id="test", trajectory_period_s=0.25) as log:
        for i in range(3):
            pts = rng.normal(size=(100, 3)).astype(np.float32)
            pts[0] = np.nan  # dropped
            log.points(PointCloud(pts, "odom", 0.1 * i))
        log.costmap(_costmap(spec, 1), 0.2)
        log.costmap(_costmap(replace(spec, origin_xy=(0.0, -1.5)), 2), 1.2)
        for i in range(5):  # stamps 0, 0.1, ..., 0.4: the strip at 0 and 0.3, the rest on close
            log.pose(Pose.from_xyz_rpy(0.1 * i, 0.0, 0.0, yaw_rad=0.2 * i, stamp_s=0.1 * i))
        for i in range(4):
            log.scalar("loss", 1.0 / (i + 1), 0.1 * i)
        log.plan([(0.0, 0.0), (1.0, 0.5), (2.0, 0.0)], 0.3)
        assert not target.exists()  # written under a temporary name until close
    assert log.closed and target.is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]  # no temporary file left
    rows = read_rrd(target)
    assert rows["world/points"] == 3
    assert rows["world/costmap"] == rows["world/uncertainty"] == 2
    assert rows["world/robot"] == 5
    assert rows["world/trajectory"] == 3
    assert rows["scalars/loss"] == 4
    assert rows["world/plan"] == 1
    assert rows["world"] == 1  # the view coordinates, static
    strip = _last_strip(target, "world/trajectory")
    np.testing.assert_allclose(np.asarray(strip)[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-6)


def test_the_trajectory_is_bounded_and_keeps_its_start_and_end(tmp_path: Path) -> None:
    target = tmp_path / "traj.rrd"
    with RerunLog(target, trajectory_period_s=100.0, max_trajectory_points=8) as log:
        for i in range(50):
            log.pose(Pose.from_xyz_rpy(float(i), 0.0, stamp_s=0.05 * i))
    strip = np.asarray(_last_strip(target, "world/trajectory"))
    assert 2 <= len(strip) <= 8
    assert strip[0, 0] == 0.0 and strip[-1, 0] == 49.0
    assert np.all(np.diff(strip[:, 0]) > 0)
    assert read_rrd(target)["world/trajectory"] == 2  # the first pose, then on close


def test_costmap_colours_unknown_translucent_lethal_red() -> None:
    cm = _costmap(GridSpec(0.1, (20, 30), (0.0, 0.0)), 3)
    rgba = costmap_rgba(cm)
    assert rgba.shape == (20, 30, 4) and rgba.dtype == np.uint8
    assert tuple(rgba[10, 15]) == LETHAL_RGBA
    assert (rgba[cm.unknown] == UNKNOWN_RGBA).all() and UNKNOWN_RGBA[3] < 128
    known = ~cm.unknown & ~cm.lethal
    assert (rgba[known][:, 3] == 255).all()
    # viridis: cost 0 dark purple, cost 1 yellow
    lo = np.zeros_like(cm.cost)
    ends = replace(cm, cost=lo, unknown=np.zeros_like(cm.unknown), lethal=np.zeros_like(cm.lethal))
    assert tuple(costmap_rgba(ends)[0, 0]) == (68, 1, 84, 255)
    assert tuple(costmap_rgba(replace(ends, cost=lo + 1))[0, 0]) == (253, 231, 37, 255)
    unc = costmap_rgba(cm, "uncertainty")
    assert (unc[cm.unknown] == UNKNOWN_RGBA).all()
    with pytest.raises(InputError, match="layer"):
        costmap_rgba(cm, "height")


def test_a_bad_target_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    afile = tmp_path / "a_file"
    afile.write_text("x")
    for bad, match in (
        (tmp_path / "missing" / "run.rrd", "does not exist"),
        (afile / "run.rrd", "does not exist"),
        (tmp_path / "run.txt", r"\.rrd"),
    ):
        with pytest.raises(InputError, match=match):
            RerunLog(bad)
    folder = tmp_path / "x.rrd"
    folder.mkdir()
    with pytest.raises(InputError, match="is a folder"):
        RerunLog(folder)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "x.rrd"]
    assert list(folder.iterdir()) == []


def test_two_logs_coexist_and_bad_calls_are_input_errors(tmp_path: Path) -> None:
    with RerunLog(tmp_path / "a.rrd") as a, RerunLog(tmp_path / "b.rrd") as b:
        a.scalar("x", 1.0, 0.0)
        b.scalar("y", 2.0, 0.0)
        b.scalar("y", 3.0, 0.1)
        with pytest.raises(InputError, match="fixed frame"):
            a.points(PointCloud(np.zeros((3, 3), np.float32), "lidar"))
        with pytest.raises(InputError, match="name"):
            a.scalar("bad name", 1.0, 0.0)
        with pytest.raises(InputError, match="finite"):
            a.scalar("x", 1.0, float("nan"))
    ra, rb = read_rrd(tmp_path / "a.rrd"), read_rrd(tmp_path / "b.rrd")
    assert ra["scalars/x"] == 1 and "scalars/y" not in ra
    assert rb["scalars/y"] == 2 and "scalars/x" not in rb
    with pytest.raises(InputError, match="after close"):
        a.scalar("x", 1.0, 0.0)
    (tmp_path / "junk.rrd").write_bytes(b"not a recording")
    with pytest.raises(InputError, match=r"junk\.rrd"):
        read_rrd(tmp_path / "junk.rrd")
    with pytest.raises(InputError, match="no such"):
        read_rrd(tmp_path / "none.rrd")


def test_without_rerun_the_error_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    with pytest.raises(DependencyError, match="pip install rerun-sdk"):
        RerunLog(tmp_path / "run.rrd")
    assert list(tmp_path.iterdir()) == []


def test_a_short_navigation_logs_scans_costmaps_and_trajectory(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from arte.pipeline import Arte, ArteConfig
    from arte.runners.episode import NavigateConfig, navigate
    from tests.sim.conftest import flat_world

    world = flat_world()
    world.goal = (2.0, 0.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    target = tmp_path / "nav.rrd"
    try:
        with RerunLog(target) as log:
            res = navigate(world, arte, replace(NavigateConfig(), max_time_s=3.0), rerun=log)
    finally:
        arte.close()
    assert res.reason == "timeout"
    rows = read_rrd(target)
    assert rows["world/points"] == arte.scans
    # at most one costmap per second of simulated time (3 s, plus the first)
    assert 1 <= rows["world/costmap"] == rows["world/uncertainty"] <= 4
    assert rows["world/robot"] == len(res.odom_xy)
    assert 3 <= rows["world/trajectory"] <= 5
    assert rows.get("world/plan", 0) >= 1
