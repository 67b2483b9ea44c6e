"""The node's goal checks (`arte.ros.plan.GoalPlanner`), on real geometry_msgs messages: a goal
in another frame, not finite, or outside the mission boundary is refused and counted; one
inside is taken. No roscore needed: the checks run before any topic."""

from __future__ import annotations

import logging
from typing import Any

import pytest

from arte.planning.field import PlannerConfig
from arte.planning.navigator import LoopConfig
from arte.ros.plan import GoalPlanner, PlanSettings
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
