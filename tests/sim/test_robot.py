"""The robot on flat ground: speed, turning in place, IMU at rest, command limits, episode end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import InputError, SimulationError
from arte.core.types import ImuBatch
from arte.sim import SimWorld
from tests.sim.conftest import flat_world

pytestmark = pytest.mark.sim


def _drive(world: SimWorld, command: tuple[float, float], seconds: float):
    out = None
    for _ in range(round(seconds / world.config.control_period_s)):
        out = world.step(command)
    assert out is not None
    return out


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_straight_drive_at_commanded_speed(flat: SimWorld, speed: float) -> None:
    flat.reset()
    a = _drive(flat, (speed, 0.0), 1.5)  # accelerate
    b = _drive(flat, (speed, 0.0), 3.0)
    measured = math.dist(a.true_pose.position[:2], b.true_pose.position[:2]) / (b.time_s - a.time_s)
    assert measured == pytest.approx(speed, rel=0.10)
    assert abs(b.true_pose.position[1]) < 0.1  # straight
    assert abs(b.true_pose.yaw_rad) < 0.05


def test_turns_in_place(flat: SimWorld) -> None:
    flat.reset()
    a = _drive(flat, (0.0, 1.0), 1.0)  # spin up
    turned = 0.0
    yaw_prev = a.true_pose.yaw_rad
    for _ in range(40):  # two seconds, unwrapped
        c = flat.step((0.0, 1.0))
        turned += math.remainder(c.true_pose.yaw_rad - yaw_prev, 2 * math.pi)
        yaw_prev = c.true_pose.yaw_rad
    assert turned / 2.0 == pytest.approx(1.0, rel=0.3)  # rad/s
    assert math.dist(a.true_pose.position[:2], c.true_pose.position[:2]) < 0.1  # in place
    assert c.imu.angular_velocity[:, 2].mean() == pytest.approx(1.0, rel=0.3)


def test_imu_at_rest_reads_gravity(flat: SimWorld) -> None:
    flat.reset()
    outs = [flat.step((0.0, 0.0)) for _ in range(10)]
    imu = ImuBatch.concatenate([o.imu for o in outs])
    acc = imu.linear_acceleration
    assert acc.shape == (100, 3)
    assert acc[:, 2].mean() == pytest.approx(9.81, abs=0.1)
    assert np.abs(acc[:, :2].mean(axis=0)).max() < 0.1
    assert np.abs(imu.angular_velocity.mean(axis=0)).max() < 0.01
    np.testing.assert_allclose(np.diff(imu.stamps_s), 0.005, atol=1e-9)


def test_odometry_drift_is_configurable() -> None:
    from arte.sim import OdomConfig

    exact = flat_world()
    drifting = flat_world(odom=OdomConfig(scale_error=0.05, yaw_rate_bias_radps=0.02))
    for w in (exact, drifting):
        w.reset()
        out = _drive(w, (1.0, 0.0), 4.0)
        placed = w.odom_origin.compose(out.odom)  # the odometry in the world frame
        err = math.dist(placed.position[:2], out.true_pose.position[:2])
        if w is exact:
            assert err < 0.02
        else:
            assert err > 0.1


def test_commands_beyond_limits_are_clipped_and_counted(flat: SimWorld) -> None:
    flat.reset()
    flat.step((5.0, 0.0))
    flat.step((0.5, -9.0))
    flat.step((0.5, 0.0))
    assert flat.stats.clipped_commands == 2
    with pytest.raises(InputError):
        flat.step((math.nan, 0.0))
    with pytest.raises(InputError):
        flat.step("fast")  # type: ignore[arg-type]


def test_leaving_the_world_ends_the_episode_cleanly() -> None:
    world = flat_world()
    world.reset(start=(12.0, 0.0, 0.0))
    world.goal = (-100.0, -100.0)
    out = None
    for _ in range(200):
        out = world.step((1.0, 0.0))
        if out.done:
            break
    assert out is not None and out.done and out.reason == "left_world"
    assert all(math.isfinite(v) for v in out.true_pose.position)
    with pytest.raises(SimulationError):
        world.step((1.0, 0.0))
    world.reset()
    assert world.step((0.0, 0.0)).done is False


def test_reaching_the_goal_ends_the_episode() -> None:
    world = flat_world()
    world.reset(start=(10.0, 0.0, 0.0))  # goal at (12, 0)
    for _ in range(80):
        out = world.step((1.0, 0.0))
        if out.done:
            break
    assert out.reason == "goal"
    assert math.dist(out.true_pose.position[:2], world.goal) <= world.config.goal_radius_m


def test_blocked_robot_is_stuck() -> None:
    from arte.sim import Rock

    world = flat_world(rocks=(Rock(-8.4, 0.0, 0.8, 0.7),), stuck_time_s=2.0)
    world.reset()
    out = None
    for _ in range(200):
        out = world.step((0.6, 0.0))
        if out.done:
            break
    assert out is not None and out.reason == "stuck"


def test_flipped_robot_ends_the_episode_without_nan() -> None:
    import mujoco

    world = flat_world()
    world.reset()
    base = world.built_model.base_qpos
    world.data.qpos[base + 2] = 0.6
    world.data.qpos[base + 3 : base + 7] = (0.0, 1.0, 0.0, 0.0)  # upside down
    mujoco.mj_forward(world.model, world.data)
    out = world.step((0.5, 0.0))
    assert out.done and out.reason == "flipped"
    assert np.isfinite(out.imu.linear_acceleration).all()
