"""`arte bag process`: ARTE over recorded bags, ROS1 and ROS2 alike; a bag with a gap, a clock
jump and a dropped topic processes to the end with the events counted."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

pytest.importorskip("mujoco")

from arte.cli.main import app
from arte.io.bags import BagError, bag_info
from arte.io.feed import Topics
from arte.pipeline import ArteConfig
from arte.runners.bag import process_bag
from arte.runners.record import damage_bag, record
from arte.runners.tour import robot_geometry

pytestmark = pytest.mark.sim

OFFSET_S = 100.0  # ROS1 times cannot go negative: the clock jump below goes back 50 s


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from arte.sim import make_world

    tmp = tmp_path_factory.mktemp("bags")
    world = make_world("env2", "online", 0)
    ros1 = record(tmp / "run.bag", seconds=10.0, world=world, stamp_offset_s=OFFSET_S)
    ros2 = record(tmp / "run.mcap", seconds=10.0, world=world, stamp_offset_s=OFFSET_S)
    damaged = tmp / "damaged.bag"
    t0 = bag_info(ros1.path).start_ns / 1e9
    damage_bag(
        ros1.path, damaged,
        gap=(t0 + 2.0, t0 + 3.5),
        drop_topic=("/imu/data", t0 + 4.5, t0 + 6.0),
        clock_jump_at_s=t0 + 7.5, jump_s=-50.0,
    )  # fmt: skip
    cfg = ArteConfig(method="mean", robot=robot_geometry(world))
    return {"ros1": ros1, "ros2": ros2, "damaged": damaged, "config": cfg, "tmp": tmp}


def test_ros1_and_ros2_recordings_give_the_same_run(bags: dict[str, Any]) -> None:
    a = process_bag(bags["ros1"].path, config=bags["config"])
    b = process_bag(bags["ros2"].path, config=bags["config"])
    assert a.arte is not None and b.arte is not None
    assert a.arte.scans >= 95  # 10 s of a 10 Hz LiDAR, each placed
    assert a.arte.scans_unplaced == 0
    assert a.arte.samples_seen > 5
    assert (a.arte.samples_seen, a.arte.scans, a.cycles) == (
        b.arte.samples_seen,
        b.arte.scans,
        b.cycles,
    )
    assert a.final_costmap is not None and b.final_costmap is not None
    assert np.array_equal(a.final_costmap.cost, b.final_costmap.cost)
    assert not {k: v for k, v in a.events.items() if v}, a.events  # a clean bag: no events
    # the samples pair the patch the LiDAR saw with the cost the IMU felt
    s = a.samples[0]
    assert s.patch.shape[0] == 3 and np.isfinite(s.patch).all() and s.cost >= 0


def test_a_damaged_bag_processes_to_the_end_with_the_events_counted(bags: dict[str, Any]) -> None:
    run = process_bag(bags["damaged"], config=bags["config"])
    a = run.arte
    assert a is not None
    clean = process_bag(bags["ros1"].path, config=bags["config"])
    ev = run.events
    # the gap: every stream silent for 1.5 s
    assert (
        ev.get("gap_scan", 0) >= 1 and ev.get("gap_pose", 0) >= 1 and ev.get("gap_imu", 0) >= 1
    ), ev
    # the dropped IMU: scans went on without it
    assert ev.get("gap_imu", 0) >= 2, ev
    # the clock jump back 50 s: the stream started afresh and the loop reset its pairing
    assert ev.get("clock_jump", 0) >= 1, ev
    assert a.time_resets["clock"] >= 1
    # to the end: the scans after the jump were all placed
    assert a.scans >= clean.arte.scans - 16  # type: ignore[union-attr]  # the 1.5 s gap lost 15
    assert a.samples_seen > 0


def test_missing_topic_names_the_topics_the_bag_has(bags: dict[str, Any]) -> None:
    with pytest.raises(BagError, match=r"/velodyne_points.*the bag has:.*/os1_cloud_node/points"):
        process_bag(bags["ros1"].path, Topics(points="/velodyne_points"), bags["config"])


def test_cli_bag_process_writes_dataset_costmaps_state_summary_and_rerun(
    bags: dict[str, Any], tmp_path: Path
) -> None:
    pytest.importorskip("rerun")
    from arte.io.rerun_log import read_rrd

    settings = Path(str(bags["ros1"].settings))
    assert settings.is_file()
    robot = yaml.safe_load(settings.read_text())["arte"]["robot"]
    assert robot["lidar_xyz_m"] == list(bags["config"].robot.lidar_xyz_m)
    out = tmp_path / "out"
    rrd = tmp_path / "run.rrd"
    res = CliRunner().invoke(
        app,
        ["bag", "process", str(bags["damaged"]), "--method", "mean", "--config", str(settings),
         "--out", str(out), "--snapshot-every", "3", "--rerun", str(rrd)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["events"]["clock_jump"] >= 1
    assert summary["samples"] > 0
    data = np.load(out / "dataset.npz")
    assert data["patch"].shape[0] == summary["samples"] == len(data["cost"])
    pngs = sorted((out / "costmaps").glob("*.png"))
    assert len(pngs) >= 3 and len(pngs) == len(list((out / "costmaps").glob("*.npz")))
    assert (out / "state.pt").is_file()
    rows = read_rrd(rrd)
    assert rows.get("world/points", 0) >= 50 and rows.get("world/costmap", 0) >= 3, rows
    assert rows.get("world/robot", 0) >= 50


def test_cli_bag_process_refuses_a_learning_method_without_an_off_model(
    bags: dict[str, Any], tmp_path: Path
) -> None:
    res = CliRunner().invoke(
        app, ["bag", "process", str(bags["ros1"].path), "--out", str(tmp_path)]
    )
    assert res.exit_code == 2
    assert "--offline" in res.output


def test_config_layout_is_shared_with_the_node(bags: dict[str, Any]) -> None:
    from arte.core.settings import from_mapping
    from arte.ros.node import NodeSettings

    s = from_mapping(
        NodeSettings, {"topics": {"points": "/ouster/points"}, "arte": {"method": "er"}}
    )
    assert s.topics.points == "/ouster/points" and s.arte.method == "er"
    assert replace(s.topics, points="/x").imu == "/imu/data"
