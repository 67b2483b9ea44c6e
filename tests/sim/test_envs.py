"""Every registered environment and condition: finite sensors, start and goal far apart, goal
reachable on the true terrain; the registry rejects unknown names; same seed, same run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import ArteError, ConfigError, InputError
from arte.sim import CONDITIONS, ENVIRONMENTS, make_world, reachable
from arte.sim.terrain import route_clear

pytestmark = pytest.mark.sim

CASES = [(e, c) for e in sorted(ENVIRONMENTS) for c in CONDITIONS]


@pytest.mark.parametrize(("env", "condition"), CASES)
def test_environment_is_sane(env: str, condition: str) -> None:
    world = make_world(env, condition, seed=0)
    assert math.dist(world.start[:2], world.goal) >= 30.0
    assert reachable(world.terrain, world.start[:2], world.goal)
    assert len(world.routes) >= 2
    for name, route in world.routes.items():
        assert route_clear(world.terrain, route), name
    scans = 0
    for _ in range(12):
        out = world.step((0.8, 0.1))
        assert np.isfinite(out.imu.linear_acceleration).all()
        assert np.isfinite(out.imu.angular_velocity).all()
        assert all(math.isfinite(v) for v in (*out.true_pose.position, *out.odom.position))
        if out.scan is not None:
            scans += 1
            assert len(out.scan) > 1000
            assert np.isfinite(out.scan.points).all()
        assert not out.done
    assert scans == 6
    assert math.isfinite(world.height_at(0.0, 0.0))


def test_unknown_names_list_the_registered_ones() -> None:
    with pytest.raises(InputError, match="env1, env2, env3"):
        make_world("env9")
    with pytest.raises(InputError, match="offline, online"):
        make_world("env1", "sunny")
    with pytest.raises(ConfigError, match="control_period_s"):
        make_world("env1", "online", 0, control_periodd_s=0.1)
    assert issubclass(InputError, ArteError)


def test_same_seed_same_trajectory() -> None:
    runs = []
    for seed in (3, 3, 4):
        w = make_world("env2", "online", seed)
        poses, acc = [], []
        for k in range(30):
            out = w.step((0.8, 0.4 * math.sin(k / 5)))
            poses.append(out.true_pose.position)
            acc.append(out.imu.linear_acceleration)
        runs.append((np.array(poses), np.concatenate(acc), out.scan.points if out.scan else None))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][1], runs[2][1])


def test_fork_replays_the_same_episode() -> None:
    world = make_world("env1", "offline", 5)
    copy = world.fork()
    a = [world.step((0.7, 0.2)).imu.linear_acceleration for _ in range(10)]
    b = [copy.step((0.7, 0.2)).imu.linear_acceleration for _ in range(10)]
    np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))
    assert copy.model is world.model
