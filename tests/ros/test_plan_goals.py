"""The node's goal checks (`arte.ros.plan.GoalPlanner`), on real geometry_msgs messages: a goal
in another frame, not finite, or outside the mission boundary is refused and counted; one
inside is taken. No roscore needed: the checks run before any topic."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arte.core.errors import InputError
from arte.core.types import GridSpec, Pose
from arte.io.stream import Cycle
from arte.pipeline import Arte, ArteConfig
from arte.planning.field import PlannerConfig
from arte.planning.navigator import LoopConfig
from arte.ros.plan import GoalPlanner, PlanSettings
from arte.runners.prior_map import PriorMap
from tests.conftest import require_or_skip


def _msgs() -> tuple[Any, Any]:
    try:
        from arte.ros._rospy import ros_module

        return ros_module("rospy"), ros_module("geometry_msgs.msg")
    except Exception as exc:
        require_or_skip(f"rospy / geometry_msgs cannot be imported: {exc}")
        raise


def _goal(geometry: Any, x: float, y: float, frame: str = "odom") -> Any:
    msg = geometry.PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = x, y
    return msg


def test_goals_outside_the_boundary_or_in_another_frame_are_refused_and_counted(
    caplog: pytest.LogCaptureFixture,
) -> None:
    rospy, geometry = _msgs()
    box = ((-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0))
    settings = PlanSettings(
        enabled=True, navigator=LoopConfig(planner=PlannerConfig(boundary_xy=box))
    )
    planner = GoalPlanner(settings, "odom", arte=None, rospy=rospy)  # type: ignore[arg-type]
    with caplog.at_level(logging.WARNING):
        planner._on_goal(_goal(geometry, 8.0, 0.0))  # outside the box
        planner._on_goal(_goal(geometry, 1.0, 1.0, frame="map"))  # another frame
        planner._on_goal(_goal(geometry, float("nan"), 0.0))
    assert planner.goals_refused == 3 and planner._new_goal is None
    assert planner.values()["goals_refused"] == 3
    planner._on_goal(_goal(geometry, 2.0, -3.0))  # inside: waits for the next cycle
    assert planner._new_goal == (2.0, -3.0) and planner.goals_refused == 3


def test_a_goal_s_drive_starts_from_the_prior_map_and_a_bad_one_stops_the_start(
    tmp_path: Path,
) -> None:
    """With `plan/prior_map`: the drive to a goal knows the prior's rock before the loop has
    seen any ground, priced again only after learning; a missing or bad map file is refused
    when the planner is built, naming the file."""
    rospy, geometry = _msgs()
    spec = GridSpec(0.05, (200, 400), (-5.0, -5.0))
    h, w = spec.shape
    known = np.ones((h, w), bool)
    cn = np.full((3, h, w), 0.1, np.float32)
    lethal = np.zeros((h, w), bool)
    rc = spec.world_to_index(np.array([[12.0, 0.0]]))[0]  # a rock 12 m ahead
    lethal[rc[0] - 4 : rc[0] + 5, rc[1] - 4 : rc[1] + 5] = True
    path = PriorMap(spec, cn, known, lethal).save(tmp_path / "tour-map.npz")

    arte = Arte(ArteConfig(method="mean"))
    try:
        planner = GoalPlanner(
            PlanSettings(enabled=True, prior_map=str(path)), "odom", arte=arte, rospy=rospy
        )
        planner._on_goal(_goal(geometry, 14.0, 0.0))
        pose = Pose.from_xyz_rpy(0.0, 0.0, 0.0, stamp_s=0.1)
        res = arte.process(pose=pose)
        assert arte.costmap is None  # no scan yet: the loop knows no ground
        planner.after_cycle(Cycle([pose], None, None, None, 0.1), res)
        assert planner.drive is not None and planner.errors == 0
        assert planner.values()["prior_pricings"] == 1
        g = planner.drive.gmap.costmap()
        at = g.spec.world_to_index(np.array([[12.0, 0.0]]))[0]
        assert g.lethal[at[0] - 2 : at[0] + 3, at[1] - 2 : at[1] + 3].any()
        free = g.spec.world_to_index(np.array([[6.0, 0.0]]))[0]
        assert not g.unknown[free[0], free[1]] and not g.lethal[free[0], free[1]]
        pose2 = Pose.from_xyz_rpy(0.1, 0.0, 0.0, stamp_s=5.0)
        planner.after_cycle(Cycle([pose2], None, None, None, 5.0), arte.process(pose=pose2))
        assert planner.values()["prior_pricings"] == 1  # the Mean rule learns nothing
    finally:
        arte.close()
    with pytest.raises(InputError, match="missing"):
        GoalPlanner(
            PlanSettings(enabled=True, prior_map=str(tmp_path / "none.npz")),
            "odom", arte=None, rospy=rospy,  # type: ignore[arg-type]
        )  # fmt: skip
    (tmp_path / "bad.npz").write_bytes(b"not a map")
    with pytest.raises(InputError, match=r"bad\.npz: not a prior map"):
        GoalPlanner(
            PlanSettings(enabled=True, prior_map=str(tmp_path / "bad.npz")),
            "odom", arte=None, rospy=rospy,  # type: ignore[arg-type]
        )  # fmt: skip
