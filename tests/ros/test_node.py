"""The live node against a real roscore: a recorded simulator run played with `rosbag play`
into `arte ros node` publishes the costmap the same bag processed offline gives; the node
saves on a service call and on shutdown, resumes on start, and keeps running through a LiDAR
dropout, saying so in its diagnostics."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("mujoco")

from arte.core.settings import to_mapping
from arte.io.bags import bag_info
from arte.pipeline import ArteConfig, save_offline, train_offline
from arte.ros.node import occupancy_grids
from arte.runners.bag import process_bag
from arte.runners.record import damage_bag, record
from arte.runners.tour import robot_geometry

# one worker for every ROS test (one roscore, no two bags played at once)
pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.xdist_group("ros")]

ARTE = Path(sys.executable).with_name("arte")
SECONDS = 12.0


@pytest.fixture(scope="module")
def run_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 12-second env2 run as a ROS1 bag, the settings file, and an Off model trained on the
    same bag's samples (mean method, offline)."""
    from arte.sim import make_world

    tmp = tmp_path_factory.mktemp("ros_run")
    world = make_world("env2", "online", 0)
    bag = tmp / "run.bag"
    record(bag, seconds=SECONDS, world=world)
    geo = robot_geometry(world)
    base = ArteConfig(robot=geo, min_online_batch=2, max_online_batch=4)
    boot = process_bag(bag, config=replace(base, method="mean"))
    off = train_offline(boot.samples, replace(base, offline=replace(base.offline, epochs=3)))
    off_path = save_offline(off, tmp / "off.pt")
    arte = replace(base, method="eru")
    settings = {
        "offline": str(off_path),
        "scan_queue": 1000,  # lossless for the comparison
        "publish_period_s": 0.2,
        "diagnostics_period_s": 0.25,
        "idle_flush_s": 1.5,
        "arte": to_mapping(arte),
    }
    cfg_path = tmp / "node.yaml"
    cfg_path.write_text(yaml.safe_dump(settings))
    return {"bag": bag, "config": cfg_path, "arte": arte, "off": off, "tmp": tmp, "world": world}


class Listener:
    """The node's outputs, kept as they arrive."""

    def __init__(self, rospy: Any, name: str = "arte") -> None:
        from arte.ros._rospy import ros_module

        nav = ros_module("nav_msgs.msg")
        diag = ros_module("diagnostic_msgs.msg")
        self.lock = threading.Lock()
        self.costmaps: list[Any] = []
        self.status: list[tuple[int, str, dict[str, str]]] = []
        self.subs = [
            rospy.Subscriber(f"/{name}/costmap", nav.OccupancyGrid, self._on_costmap, queue_size=5),
            rospy.Subscriber("/diagnostics", diag.DiagnosticArray, self._on_diag, queue_size=50),
        ]

    def _on_costmap(self, msg: Any) -> None:
        with self.lock:
            self.costmaps.append(msg)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.name.startswith("arte"):
                with self.lock:
                    self.status.append(
                        (st.level, st.message, {kv.key: kv.value for kv in st.values})
                    )

    def latest(self) -> dict[str, str]:
        with self.lock:
            return dict(self.status[-1][2]) if self.status else {}

    def close(self) -> None:
        for s in self.subs:
            s.unregister()


def _wait(pred: Any, timeout_s: float, what: str, detail: Any = None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.1)
    extra = f": {detail()}" if detail is not None else ""
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}{extra}")


def _settle(listener: Listener, quiet_s: float = 3.0, timeout_s: float = 60.0) -> dict[str, str]:
    """Wait until the node's cycle count has not moved for `quiet_s`; its last diagnostics."""
    deadline = time.monotonic() + timeout_s
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        d = listener.latest()
        key = (d.get("cycles"), d.get("published"))
        if key != last:
            last, since = key, time.monotonic()
        elif d and time.monotonic() - since >= quiet_s:
            return d
        time.sleep(0.1)
    raise AssertionError("the node did not settle")


@pytest.fixture
def start_node(roscore: str, tmp_path: Path) -> Iterator[Any]:
    procs: list[subprocess.Popen[bytes]] = []

    def start(config: Path, *params: str, name: str = "arte") -> subprocess.Popen[bytes]:
        log = (tmp_path / f"{name}-{len(procs)}.log").open("wb")
        p = subprocess.Popen(
            [str(ARTE), "ros", "node", "--config", str(config), f"__name:={name}", *params],
            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        p.log_path = log.name  # type: ignore[attr-defined]
        procs.append(p)
        return p

    yield start
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()


def _wait_ready(rospy: Any, proc: Any, name: str = "arte") -> None:
    try:
        rospy.wait_for_service(f"/{name}/save_state", timeout=60)
    except Exception as exc:
        raise AssertionError(
            f"node did not come up: {Path(proc.log_path).read_text()[-3000:]}"
        ) from exc


def _play(bag: Path) -> None:
    # -d: wait after advertising, so the node's subscribers are connected before the first
    # message (rosbag play does not wait for subscribers)
    subprocess.run(["rosbag", "play", "--quiet", "-d", "2", str(bag)], check=True, timeout=120)


def test_node_publishes_the_costmap_the_offline_run_gives(
    ros_test_node: Any, run_files: dict[str, Any], start_node: Any
) -> None:
    rospy = ros_test_node
    listener = Listener(rospy)
    proc = start_node(run_files["config"])
    _wait_ready(rospy, proc)
    clouds = bag_info(run_files["bag"]).topics["/os1_cloud_node/points"].count
    _play(run_files["bag"])

    def all_in() -> bool:
        d = listener.latest()
        return (
            bool(d)
            and int(d["scans"]) + int(d["scans_unplaced"]) >= clouds
            and int(d["published"]) > 0
        )

    _wait(all_in, 60, "the node to take every scan", listener.latest)
    d = _settle(listener)  # after the idle flush the last costmap goes out
    assert d["received_points"] == str(clouds), d
    assert d.get("dropped_queue_points") is None, d
    assert int(d["learning_steps"]) > 0, d
    with listener.lock:
        msg = listener.costmaps[-1]
    listener.close()

    offline = process_bag(run_files["bag"], config=run_files["arte"], offline=run_files["off"])
    cm = offline.final_costmap
    assert cm is not None
    assert int(d["samples"]) == offline.arte.samples_seen  # type: ignore[union-attr]
    assert int(d["learning_steps"]) == offline.arte.step_count  # type: ignore[union-attr]
    cost, _ = occupancy_grids(cm)
    assert (msg.info.height, msg.info.width) == cm.spec.shape
    assert msg.info.origin.position.x == pytest.approx(cm.spec.origin_xy[0])
    assert msg.header.frame_id == "odom"
    live = np.asarray(msg.data, np.int8).reshape(cm.spec.shape)
    diff = np.argwhere(live != cost)
    assert not len(diff), (
        f"{len(diff)} cells differ, e.g. {[(tuple(i), int(live[tuple(i)]), int(cost[tuple(i)])) for i in diff[:3]]}; "
        f"cycles live {d['cycles']} offline {offline.cycles}; live {d}; offline events {offline.events}"
    )


def test_node_saves_resumes_and_survives_a_lidar_dropout(
    ros_test_node: Any, run_files: dict[str, Any], start_node: Any
) -> None:
    rospy = ros_test_node
    from arte.ros._rospy import ros_module

    std_srvs = ros_module("std_srvs.srv")
    tmp = run_files["tmp"]
    state = tmp / "node_state.pt"
    damaged = tmp / "dropout.bag"
    if not damaged.exists():
        start = bag_info(run_files["bag"]).start_ns / 1e9
        damage_bag(
            run_files["bag"],
            damaged,
            drop_topic=("/os1_cloud_node/points", start + 4.0, start + 7.0),
        )
    listener = Listener(rospy)
    rrd = tmp / "node.rrd"
    proc = start_node(run_files["config"], f"_state:={state}", f"_rerun:={rrd}")
    _wait_ready(rospy, proc)
    _play(damaged)
    _wait(lambda: int(listener.latest().get("learning_steps", 0)) > 0, 60, "learning")
    _settle(listener)
    with listener.lock:
        warned = [s for s in listener.status if s[0] == 1 and "points" in s[1]]
    assert warned, "no WARN for the LiDAR dropout"
    d = listener.latest()
    assert int(d.get("gap_scan", 0)) >= 1, d
    assert int(d["scans"]) > 0
    # save on a service call
    save = rospy.ServiceProxy("/arte/save_state", std_srvs.Trigger)
    reply = save()
    assert reply.success, reply.message
    assert state.is_file()
    saved_at = state.stat().st_mtime_ns
    samples = int(d["samples"])
    # save on shutdown
    proc.send_signal(signal.SIGINT)
    proc.wait(30)
    assert proc.returncode == 0, Path(proc.log_path).read_text()[-3000:]
    assert state.stat().st_mtime_ns >= saved_at
    # the Rerun log, closed at shutdown, reads back
    if importlib.util.find_spec("rerun") is not None:
        from arte.io.rerun_log import read_rrd

        rows = read_rrd(rrd)
        assert rows.get("world/points", 0) > 50 and rows.get("world/costmap", 0) > 2, rows
    # resume on start
    listener.status.clear()
    proc2 = start_node(run_files["config"], f"_state:={state}")
    _wait_ready(rospy, proc2)
    _wait(lambda: bool(listener.latest()), 20, "diagnostics")
    d2 = listener.latest()
    assert d2["resumed"] == "True", d2
    assert int(d2["samples"]) == samples, (d2, samples)
    listener.close()


def test_node_refuses_a_state_file_that_does_not_fit(
    roscore: str, run_files: dict[str, Any], tmp_path: Path
) -> None:
    bad = tmp_path / "bad_state.pt"
    bad.write_bytes(b"not a checkpoint")
    out = subprocess.run(
        [str(ARTE), "ros", "node", "--config", str(run_files["config"]), "__name:=arte_bad", f"_state:={bad}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2, out.stdout + out.stderr
    assert "bad_state.pt" in out.stderr


def test_nested_private_parameters_reach_the_settings(
    roscore: str, run_files: dict[str, Any]
) -> None:
    # a misspelt nested ARTE setting given as `_arte/methd:=er` is refused by name: the
    # command-line parameter went through the parameter server into the settings
    out = subprocess.run(
        [str(ARTE), "ros", "node", "--config", str(run_files["config"]), "__name:=arte_typo", "_arte/methd:=er"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2, out.stdout + out.stderr
    assert "unknown setting(s) ['methd']" in out.stderr


def test_ctrl_c_while_waiting_for_the_master_is_one_line_and_130(tmp_path: Path) -> None:
    # no master at this port: the node says where it waits, and Ctrl-C there used to end in
    # rospy's traceback ("Failed to initialize time")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOME": str(tmp_path),
           "PYTHONUNBUFFERED": "1"}  # fmt: skip
    p = subprocess.Popen([str(ARTE), "ros", "node"], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)  # fmt: skip
    assert p.stdout is not None
    first = p.stdout.readline()  # blocks until the node speaks
    assert f"waiting for the ROS master at http://127.0.0.1:{port}" in first, first
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    try:
        rest = p.communicate(timeout=60)[0]
    finally:
        p.kill()
    assert p.returncode == 130, rest
    assert "Traceback" not in rest and "interrupted while waiting for the ROS master" in rest


def test_the_node_plans_to_a_goal_and_commands_the_robot(
    ros_test_node: Any, run_files: dict[str, Any], start_node: Any
) -> None:
    """With ~plan/enabled and ~plan/cmd_vel: a goal on /move_base_simple/goal, then the bag
    played: a nav_msgs/Path ending at the goal comes on ~path, and Twists on cmd_vel."""
    from arte.ros._rospy import ros_module

    rospy = ros_test_node
    geometry = ros_module("geometry_msgs.msg")
    nav = ros_module("nav_msgs.msg")
    # the goal: where the recorded drive ended, in the odometry frame (the robot saw it)
    traj = process_bag(run_files["bag"], config=replace(run_files["arte"], method="mean"))
    end = traj.trajectory[-1].position
    goal = (float(end[0]), float(end[1]))
    settings = yaml.safe_load(run_files["config"].read_text())
    settings["arte"]["method"] = "mean"
    settings["plan"] = {"enabled": True, "cmd_vel": True, "cmd_vel_topic": "/arte_test/cmd_vel"}
    cfg = run_files["tmp"] / "plan.yaml"
    cfg.write_text(yaml.safe_dump(settings))
    lock = threading.Lock()
    paths: list[Any] = []
    twists: list[Any] = []

    def keep(box: list[Any]) -> Any:
        def on(msg: Any) -> None:
            with lock:
                box.append(msg)

        return on

    subs = [
        rospy.Subscriber("/planner/path", nav.Path, keep(paths), queue_size=10),
        rospy.Subscriber("/arte_test/cmd_vel", geometry.Twist, keep(twists), queue_size=100),
    ]
    listener = Listener(rospy, name="planner")
    pub = rospy.Publisher("/move_base_simple/goal", geometry.PoseStamped, queue_size=1, latch=True)
    proc = start_node(cfg, name="planner")
    _wait_ready(rospy, proc, name="planner")
    _wait(lambda: pub.get_num_connections() > 0, 30, "the node to subscribe to the goal")
    msg = geometry.PoseStamped()
    msg.header.frame_id = "odom"
    msg.pose.position.x, msg.pose.position.y = goal
    msg.pose.orientation.w = 1.0
    pub.publish(msg)
    _play(run_files["bag"])
    log = lambda: Path(proc.log_path).read_text()[-3000:]  # noqa: E731
    _wait(lambda: bool(paths) and bool(twists), 90, "a path and a command", log)
    d = _settle(listener)
    for s in subs:
        s.unregister()
    listener.close()
    pub.unregister()
    with lock:
        path, n_twists = paths[0], len(twists)
    assert path.header.frame_id == "odom" and len(path.poses) >= 2
    last = path.poses[-1].pose.position
    assert np.hypot(last.x - goal[0], last.y - goal[1]) < 0.3, (last, goal)
    assert n_twists > 0 and int(d["commands_published"]) > 0, d
    assert d["goals"] == "1" and d["plan_errors"] == "0", d
