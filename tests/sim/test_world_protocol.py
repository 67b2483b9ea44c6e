"""SimWorld satisfies arte.core.World (statically: the annotated assignments below are checked
by mypy; at run time: the protocols are runtime_checkable)."""

from __future__ import annotations

import pytest

from arte.core import StepOutput, TerrainTruth, World
from arte.core.world import RobotModel
from arte.sim import SimWorld

pytestmark = pytest.mark.sim


def as_world(world: SimWorld) -> World:
    """A SimWorld where a World is wanted: mypy checks the structural match here."""
    return world


def test_sim_world_is_a_world(flat: SimWorld) -> None:
    world: World = as_world(flat)
    assert isinstance(world, World)
    assert isinstance(world.terrain, TerrainTruth)
    assert isinstance(world.robot, RobotModel)
    world.reset()
    out = world.step((0.5, 0.0))
    assert isinstance(out, StepOutput)
    assert out.time_s == pytest.approx(world.time_s - flat.config.timestep_s)
    assert world.robot.geometry().wheel_radius_m == flat.robot.wheel_radius_m
    assert world.terrain.half_extent_m == (15.0, 10.0)
    assert world.odom_to_world().position[:2] == pytest.approx(
        world.odom_origin.position[:2], abs=0.01
    )
    assert set(world.routes) == set(flat.routes)


def test_a_stand_in_without_step_is_not_a_world() -> None:
    class Half:
        pose = None

    assert not isinstance(Half(), World)
