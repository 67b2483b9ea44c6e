"""Tasks: GoToGoal ends at the goal; Roam has no goal and ends only on left_world, flipped,
stuck or timeout; make_world chooses the task by name."""

from __future__ import annotations

import pytest

from arte.core.errors import InputError
from arte.sim import TASKS, GoToGoal, LidarConfig, Roam, SimWorld, make_world
from arte.sim.tasks import task_by_name
from tests.sim.conftest import flat_world

pytestmark = pytest.mark.sim


def _drive_until_done(world: SimWorld, command: tuple[float, float], steps: int) -> str | None:
    for _ in range(steps):
        out = world.step(command)
        if out.done:
            return out.reason
    return None


def _world(max_time_s: float = 0.0) -> SimWorld:
    """The flat world (goal at (12, 0)) without a LiDAR."""
    return flat_world(lidar=LidarConfig(enabled=False), max_time_s=max_time_s)


def test_go_to_goal_ends_at_the_goal_and_roam_drives_past_it() -> None:
    goal = _world()
    assert isinstance(goal.task, GoToGoal) and goal.task.name == "goal"
    goal.reset(start=(9.0, 0.0, 0.0))
    assert _drive_until_done(goal, (1.0, 0.0), 80) == "goal"
    roam = SimWorld(
        goal.terrain, goal.start, goal.goal, goal.config, built=goal.built_model, task=Roam()
    )
    roam.reset(start=(9.0, 0.0, 0.0))
    assert _drive_until_done(roam, (1.0, 0.0), 200) == "left_world"
    assert roam.pose.position[0] > goal.goal[0] + 1.0


def test_go_to_goal_follows_the_world_goal_or_its_own() -> None:
    world = _world()
    world.goal = (-100.0, -100.0)  # moved away: driving through (12, 0) does not end there
    world.reset(start=(11.0, 0.0, 0.0))
    assert _drive_until_done(world, (1.0, 0.0), 200) == "left_world"
    own = SimWorld(
        world.terrain, world.start, world.goal, world.config, built=world.built_model,
        task=GoToGoal((-7.0, 0.0)),
    )  # fmt: skip
    assert _drive_until_done(own, (1.0, 0.0), 80) == "goal"


def test_roam_ends_on_timeout_and_on_stuck() -> None:
    world = _world(max_time_s=1.0)
    roam = SimWorld(
        world.terrain, world.start, world.goal, world.config, built=world.built_model,
        task=Roam(),
    )  # fmt: skip
    assert _drive_until_done(roam, (0.5, 0.0), 40) == "timeout"
    assert roam.time_s == pytest.approx(1.0, abs=0.01)
    from arte.sim import Rock

    blocked = flat_world(
        rocks=(Rock(-8.4, 0.0, 0.8, 0.7),), stuck_time_s=2.0, lidar=LidarConfig(enabled=False)
    )
    stuck = SimWorld(
        blocked.terrain, blocked.start, blocked.goal, blocked.config,
        built=blocked.built_model, task=Roam(),
    )  # fmt: skip
    assert _drive_until_done(stuck, (0.6, 0.0), 200) == "stuck"
    assert stuck.task.stuck_s >= 2.0


def test_fork_copies_the_task() -> None:
    world = _world()
    roam = SimWorld(
        world.terrain, world.start, world.goal, world.config, built=world.built_model,
        task=Roam(),
    )  # fmt: skip
    copy = roam.fork()
    assert isinstance(copy.task, Roam) and copy.task is not roam.task


def test_tasks_by_name() -> None:
    assert TASKS == ("goal", "roam")
    assert isinstance(task_by_name("goal"), GoToGoal)
    assert isinstance(task_by_name("roam"), Roam)
    with pytest.raises(InputError, match="goal, roam"):
        task_by_name("race")
    world = make_world("env1", "offline", 0, task="roam", lidar=LidarConfig(enabled=False))
    assert isinstance(world.task, Roam)
    assert isinstance(make_world("env1", "offline", 0, task=GoToGoal()).task, GoToGoal)
