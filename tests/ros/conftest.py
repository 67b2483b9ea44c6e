"""A real roscore for the ROS tests (Debian's ros-core), one per session on a free port.

Locally a missing ROS skips these tests; under CI (ARTE_REQUIRE_OPTIONAL=1) it fails them."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
import xmlrpc.client
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import require_or_skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def roscore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The master's URI; ROS_MASTER_URI is set for this process and its children."""
    if shutil.which("roscore") is None:
        require_or_skip("roscore not found (apt-get install ros-core)")
    try:
        from arte.ros._rospy import ros_module

        ros_module("rospy")
    except ImportError as exc:
        require_or_skip(f"rospy cannot be imported: {exc}")
    port = _free_port()
    uri = f"http://127.0.0.1:{port}"
    home = tmp_path_factory.mktemp("ros_home")
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_HOME": str(home), "ROS_IP": "127.0.0.1"}
    env.pop("ROS_HOSTNAME", None)
    log = (Path(home) / "roscore.log").open("w")
    proc = subprocess.Popen(
        ["roscore", "-p", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT
    )
    master = xmlrpc.client.ServerProxy(uri)
    deadline = time.monotonic() + 30
    while True:
        try:
            master.getSystemState("/arte_test")
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail(
                    f"roscore did not start: {(Path(home) / 'roscore.log').read_text()[-2000:]}"
                )
            time.sleep(0.2)
    old = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_IP")}
    os.environ.update({"ROS_MASTER_URI": uri, "ROS_HOME": str(home), "ROS_IP": "127.0.0.1"})
    try:
        yield uri
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(scope="session")
def ros_test_node(roscore: str):  # type: ignore[no-untyped-def]
    """rospy, initialised once in this process as an anonymous test node."""
    from arte.ros._rospy import ros_module

    rospy = ros_module("rospy")
    rospy.init_node("arte_test", anonymous=True, disable_signals=True)
    return rospy
