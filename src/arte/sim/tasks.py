"""Tasks: when an episode ends, apart from the physics that it judges (dm_control's split).

`Task` owns the ends every episode has (in this order): "flipped", "left_world", the task's own
end (`GoToGoal`: "goal"), "stuck", "timeout". `SimWorld` asks its task after every IMU sample;
"unstable" (the physics blew up) is the world's own. Thresholds come from `SimConfig`
(`max_tilt_deg`, `world_margin_m`, `goal_radius_m`, `stuck_time_s`, `stuck_speed_mps`,
`max_time_s`).
"""

from __future__ import annotations

import math

from arte.core.errors import InputError
from arte.sim.physics import Physics

XY = tuple[float, float]


class Task:
    """The base task: the episode ends only when the robot flips, leaves the world, is stuck or
    runs out of time. Subclasses add their own end in `reached`.

    A task is stateful (the time the robot has been stuck): one task per world; `SimWorld.fork`
    copies it.
    """

    name = "task"

    def __init__(self) -> None:
        self._stuck_s = 0.0

    def reset(self) -> None:
        """A new episode starts."""
        self._stuck_s = 0.0

    @property
    def stuck_s(self) -> float:
        """How long a non-zero command has not moved the robot."""
        return self._stuck_s

    def reached(self, physics: Physics, goal: XY, x: float, y: float) -> str | None:
        """The task's own end at base position (x, y) (`goal`: the world's), or None (the base
        task has none)."""
        return None

    def check(
        self,
        physics: Physics,
        goal: XY,
        x: float,
        y: float,
        up_z: float,
        command: tuple[float, float],
        dt_s: float,
    ) -> str | None:
        """Why the episode ends after this period of `dt_s` under `command`, or None.

        `goal` is the world's goal (`SimWorld.goal`), (x, y) the base's world position and
        `up_z` the world z of the body's z axis.
        """
        cfg = physics.config
        if up_z < math.cos(math.radians(cfg.max_tilt_deg)):
            return "flipped"
        if not physics.terrain.inside(x, y, cfg.world_margin_m):
            return "left_world"
        own = self.reached(physics, goal, x, y)
        if own is not None:
            return own
        vel = physics.base_velocity
        moving = math.hypot(vel[0], vel[1]) >= cfg.stuck_speed_mps or abs(vel[5]) >= 0.05
        commanded = abs(command[0]) > 0.1 or abs(command[1]) > 0.2
        self._stuck_s = self._stuck_s + dt_s if (commanded and not moving) else 0.0
        if self._stuck_s >= cfg.stuck_time_s:
            return "stuck"
        if cfg.max_time_s > 0 and physics.data.time >= cfg.max_time_s:
            return "timeout"
        return None


class Roam(Task):
    """Drive anywhere: no goal; ends only on "left_world", "flipped", "stuck" or "timeout"."""

    name = "roam"


class GoToGoal(Task):
    """Reach the goal: ends with "goal" within `SimConfig.goal_radius_m` of it (and on
    everything the base task ends on). The goal is `goal` (x, y), or the world's
    (`SimWorld.goal`, read at every check) when None."""

    name = "goal"

    def __init__(self, goal: XY | None = None) -> None:
        super().__init__()
        self.goal = None if goal is None else (float(goal[0]), float(goal[1]))

    def reached(self, physics: Physics, goal: XY, x: float, y: float) -> str | None:
        gx, gy = goal if self.goal is None else self.goal
        radius = physics.config.goal_radius_m
        return "goal" if math.hypot(x - gx, y - gy) <= radius else None


TASKS = ("goal", "roam")
"""The tasks `make_world` builds by name: "goal" (GoToGoal to the world's goal), "roam"."""


def task_by_name(name: str) -> Task:
    """A new task `name` ("goal" or "roam"; see TASKS); InputError otherwise."""
    if name == "goal":
        return GoToGoal()
    if name == "roam":
        return Roam()
    raise InputError(f"unknown task {name!r}; registered: {', '.join(TASKS)}")
