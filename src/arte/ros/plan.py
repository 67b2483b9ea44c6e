"""Planning on the live node: a goal on `/move_base_simple/goal` (geometry_msgs/PoseStamped, in
the odometry frame) is planned for through `arte.runners.drive.Drive` (the costmap joined to
the planner, as the simulator episode plans): each new costmap is fused into its global
costmap, and after each cycle RRTx's path goes out on `~path` (nav_msgs/Path) when it replanned
and, with `cmd_vel` on, MPPI's command on `cmd_vel` (geometry_msgs/Twist). At the goal (within
`goal_radius_m`) a zero Twist goes out and the goal is dropped. With `prior_map` (a map kept
from an earlier tour, `arte.runners.prior_map`, in this odometry frame) the drive to each goal
starts from that map priced by the loop's model, priced again after learning at most every
`prior_period_s`, as the simulator episode's `--prior` does. Off by default
(`PlanSettings.enabled`); docs/ros.md.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arte.core.limits import check_number
from arte.core.types import Pose
from arte.io.stream import Cycle
from arte.pipeline import Arte, CycleResult
from arte.planning.field import inside_polygon
from arte.planning.global_map import GlobalMapConfig
from arte.planning.navigator import LoopConfig
from arte.ros._rospy import ros_module
from arte.runners.drive import Drive
from arte.runners.prior_map import PRIOR_PERIOD_S, PriorMap, PriorPricing


@dataclass(frozen=True, slots=True)
class PlanSettings:
    """Planning on the node (`~plan/...`; off by default: the node then only maps).

    Attributes:
        enabled: subscribe to `goal_topic` and publish the planner's path on `~path`.
        goal_topic: geometry_msgs/PoseStamped goals, in the odometry frame (`odom_frame`; a
            goal in another frame is refused with a warning). A new goal replaces the last.
        cmd_vel: also publish the tracker's command on `cmd_vel_topic`.
        cmd_vel_topic: geometry_msgs/Twist commands (linear.x m/s, angular.z rad/s).
        goal_radius_m: the goal is reached within this distance: a zero Twist, and the goal is
            dropped. 1.0 m: the simulator episode's goal radius.
        navigator: the navigator's settings, their one home (`arte.planning.navigator.
            LoopConfig`, as the simulator episode's; `plan/navigator/replan_period_s` ...; the
            periods in the messages' time, the cycles' stamps).
        global_map: the global costmap's geometry, centred halfway from the robot to the goal
            when the goal comes.
        prior_map: a tour's kept map (`<set>-map.npz`, `PriorMap.save`) in `odom_frame`: each
            goal's global costmap starts from it, priced by the loop's model ("" none). Read
            when the node starts: a missing or bad file stops the start, naming the file.
        prior_period_s: the prior map is priced again after the model learned, at most this
            often (the messages' time).
    """

    enabled: bool = False
    goal_topic: str = "/move_base_simple/goal"
    cmd_vel: bool = False
    cmd_vel_topic: str = "cmd_vel"
    goal_radius_m: float = 1.0
    navigator: LoopConfig = field(default_factory=LoopConfig)
    global_map: GlobalMapConfig = field(default_factory=GlobalMapConfig)
    prior_map: str = ""
    prior_period_s: float = PRIOR_PERIOD_S

    def __post_init__(self) -> None:
        check_number("PlanSettings", "goal_radius_m", self.goal_radius_m, lo=0, lo_open=True,
                     hi=1e4)  # fmt: skip
        check_number("PlanSettings", "prior_period_s", self.prior_period_s, lo=0, hi=1e5)


class GoalPlanner:
    """The node's planning (see the module docstring): `start` wires the topics; the worker
    calls `after_cycle` after each cycle, with the loop's lock held.

    Attributes:
        drive: planning to the latest goal (None: no goal, or it was reached or failed).
        prior: the prior map (`PlanSettings.prior_map`), None without one.
        goals, goals_reached, errors, paths, commands, prior_pricings: counts for the
            diagnostics.
    """

    def __init__(self, settings: PlanSettings, odom_frame: str, arte: Arte, rospy: Any) -> None:
        self.settings = settings
        self.odom_frame = odom_frame
        self.arte = arte
        self.rospy = rospy
        self.drive: Drive | None = None
        self.goal: tuple[float, float] | None = None
        self._new_goal: tuple[float, float] | None = None
        self._lock = threading.Lock()
        self.goals = self.goals_reached = self.errors = self.paths = self.commands = 0
        self.goals_refused = 0
        self.pub_cmd: Any = None
        self.prior = PriorMap.load(settings.prior_map) if settings.prior_map else None
        self._pricing: PriorPricing | None = None
        self.prior_pricings = 0

    def start(self) -> None:
        """Advertise `~path` (and the command topic) and subscribe to the goals."""
        rospy, plan = self.rospy, self.settings
        self._geometry = ros_module("geometry_msgs.msg")
        self._nav = ros_module("nav_msgs.msg")
        self.pub_path = rospy.Publisher("~path", self._nav.Path, queue_size=1, latch=True)
        if plan.cmd_vel:
            self.pub_cmd = rospy.Publisher(plan.cmd_vel_topic, self._geometry.Twist, queue_size=1)
        self.sub = rospy.Subscriber(
            plan.goal_topic, self._geometry.PoseStamped, self._on_goal, queue_size=1
        )

    def _on_goal(self, msg: Any) -> None:
        frame = msg.header.frame_id.lstrip("/")
        if frame and frame != self.odom_frame.lstrip("/"):
            self.rospy.logwarn(
                "arte: goal refused: it is in frame %r, the planner plans in %r",
                frame, self.odom_frame,
            )  # fmt: skip
            self.goals_refused += 1
            return
        xy = (float(msg.pose.position.x), float(msg.pose.position.y))
        if not all(math.isfinite(v) for v in xy):
            self.rospy.logwarn("arte: goal refused: not finite %r", xy)
            self.goals_refused += 1
            return
        boundary = self.settings.navigator.planner.boundary_xy
        if (
            boundary is not None
            and not inside_polygon(
                np.array([xy[0]]), np.array([xy[1]]), np.asarray(boundary, np.float64)
            )[0]
        ):
            self.rospy.logwarn(
                "arte: goal refused: (%.2f, %.2f) is outside the mission boundary "
                "(plan/navigator/planner/boundary_xy, odometry frame)", *xy,
            )  # fmt: skip
            self.goals_refused += 1
            return
        with self._lock:
            self._new_goal = xy

    def after_cycle(self, c: Cycle, res: CycleResult) -> None:
        """Plan after one cycle; a failure drops the goal (counted, logged), the node maps on."""
        try:
            self._plan(c, res)
        except Exception:
            import traceback

            self.errors += 1
            self.drive, self.goal = None, None
            self.rospy.logerr("arte: planning failed:\n%s", traceback.format_exc())

    def _plan(self, c: Cycle, res: CycleResult) -> None:
        plan, arte = self.settings, self.arte
        pose: Pose | None = c.poses[-1] if c.poses else arte.pose
        with self._lock:
            goal, self._new_goal = self._new_goal, None
            if goal is not None and pose is None:  # no pose yet: the goal waits
                self._new_goal, goal = goal, None
        if goal is not None and pose is not None:
            x0, y0 = float(pose.position[0]), float(pose.position[1])
            centre = (0.5 * (x0 + goal[0]), 0.5 * (y0 + goal[1]))
            cfg = arte.config
            self.drive = Drive(goal, cfg.robot, plan.navigator, plan.global_map, centre, cfg.seed)
            self.goal = goal
            self.goals += 1
            if self.prior is not None:  # each goal's global map starts from the prior
                self._pricing = PriorPricing(self.prior, plan.prior_period_s)
            if arte.costmap is not None:  # what the loop knows now
                self.drive.fuse(arte.costmap)
            self.rospy.loginfo("arte: planning to (%.2f, %.2f)", *goal)
        drive = self.drive
        if drive is None or self.goal is None:
            return
        if goal is None:  # a new goal fused the costmap already
            drive.take(arte, res)
        if self._pricing is not None:
            priced = self._pricing.due_costmap(arte, c.end_s)
            if priced is not None:
                drive.fuse_prior(priced)
                self.prior_pricings += 1
        if pose is None or arte.costmap is None:
            return
        x, y, yaw = float(pose.position[0]), float(pose.position[1]), pose.yaw_rad
        if math.hypot(x - self.goal[0], y - self.goal[1]) <= plan.goal_radius_m:
            self.goals_reached += 1
            self.drive, self.goal = None, None
            self._publish_command((0.0, 0.0))
            self.rospy.loginfo("arte: goal reached at (%.2f, %.2f)", x, y)
            return
        cmd = drive.step(c.end_s, (x, y, yaw))
        if drive.replanned:
            self._publish_path(drive.path(), c.end_s)
        self._publish_command(cmd)

    def _publish_path(self, path: np.ndarray, stamp_s: float) -> None:
        msg = self._nav.Path()
        msg.header.stamp = self.rospy.Time.from_sec(max(stamp_s, 0.0))
        msg.header.frame_id = self.odom_frame
        for k, (px, py) in enumerate(path):
            ps = self._geometry.PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = float(px), float(py)
            a, b = (path[k], path[k + 1]) if k + 1 < len(path) else (path[max(k - 1, 0)], path[k])
            heading = math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))
            ps.pose.orientation.z = math.sin(0.5 * heading)
            ps.pose.orientation.w = math.cos(0.5 * heading)
            msg.poses.append(ps)
        self.pub_path.publish(msg)
        self.paths += 1

    def _publish_command(self, cmd: tuple[float, float]) -> None:
        if self.pub_cmd is None:
            return
        twist = self._geometry.Twist()
        twist.linear.x, twist.angular.z = float(cmd[0]), float(cmd[1])
        self.pub_cmd.publish(twist)
        self.commands += 1

    def values(self) -> dict[str, Any]:
        """The diagnostics' values of the planning."""
        goal = self.goal
        return {
            "goal": "none" if goal is None else f"{goal[0]:.2f},{goal[1]:.2f}",
            "goals": self.goals,
            "goals_reached": self.goals_reached,
            "goals_refused": self.goals_refused,
            "paths_published": self.paths,
            "commands_published": self.commands,
            "plan_errors": self.errors,
            "prior_pricings": self.prior_pricings,
        }
