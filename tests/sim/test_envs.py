"""Every registered environment and condition: finite sensors, start and goal far apart, goal
reachable on the true terrain; the registry rejects unknown names; same seed, same run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import ArteError, ConfigError, InputError
from arte.sim import CONDITIONS, ENVIRONMENTS, LidarConfig, make_world, reachable
from arte.sim.envs import get_env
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


# --- issue 30: each band's look, and the change only where each environment's story puts it


def _band_class(terrain, y0: float) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """The most common (ground, vegetation) of a band's route line, x in [-11, 11]."""
    xs = np.linspace(-11, 11, 221)
    r, c = terrain.nearest_index(xs, np.full_like(xs, y0))
    pairs = list(zip(terrain.ground[r, c].tolist(), terrain.vegetation[r, c].tolist(), strict=True))
    return max(set(pairs), key=pairs.count)


def _look(terrain, cls: tuple[int, int]) -> tuple[float, ...]:  # type: ignore[no-untyped-def]
    """What the LiDAR sees of a class: cobbles, visible roughness, canopy height and density."""
    g = terrain.params.grounds[cls[0]]
    v = terrain.params.vegetations[cls[1]] if cls[1] >= 0 else None
    return (
        g.cobbles_per_m2 * g.cobble_height_m, g.meso_roughness_m,
        v.height_m if v else 0.0, v.density if v else 0.0,
    )  # fmt: skip


@pytest.mark.parametrize(("env", "condition"), CASES)
def test_each_route_band_has_a_look_of_its_own(env: str, condition: str) -> None:
    terrain = make_world(env, condition, seed=0, lidar=LidarConfig(enabled=False)).terrain
    looks = {
        b: _look(terrain, _band_class(terrain, y))
        for b, y in (("direct", 0.0), ("north", 10.0), ("south", -10.0))
    }
    assert len(set(looks.values())) == 3, looks


@pytest.mark.parametrize("env", ["env1", "env2"])
def test_rain_changes_only_what_the_lidar_cannot_see(env: str) -> None:
    off = make_world(env, "offline", 0, lidar=LidarConfig(enabled=False)).terrain
    on = make_world(env, "online", 0, lidar=LidarConfig(enabled=False)).terrain
    np.testing.assert_array_equal(off.smooth_height, on.smooth_height)
    np.testing.assert_array_equal(off.tufts, on.tufts)
    assert not np.array_equal(off.height, on.height)


def test_env3_tramples_the_trail_only() -> None:
    off = make_world("env3", "offline", 0, lidar=LidarConfig(enabled=False)).terrain
    on = make_world("env3", "online", 0, lidar=LidarConfig(enabled=False)).terrain
    trail = _band_class(off, 0.0)[1]
    for b in (10.0, -10.0):  # the detours are as they were
        cls = _band_class(off, b)
        assert cls == _band_class(on, b) and cls[1] != trail
        assert off.params.grounds[cls[0]] == on.params.grounds[cls[0]]
        assert cls[1] < 0 or off.params.vegetations[cls[1]] == on.params.vegetations[cls[1]]
    before, after = off.params.vegetations[trail], on.params.vegetations[trail]
    assert after.height_m < before.height_m and after.vibration_npm2 < 0.2 * before.vibration_npm2
    far = lambda t: t.tufts[np.abs(t.tufts[:, 1]) > 4.0]  # noqa: E731
    assert far(off).shape[0] > 0
    np.testing.assert_array_equal(np.sort(far(off), axis=0), np.sort(far(on), axis=0))


@pytest.mark.parametrize("env", ["env1", "env2", "env3"])
def test_the_open_ground_between_the_bands_is_the_same_in_both_conditions(env: str) -> None:
    # the ground the robot crosses to reach a detour band is the base ground: if the change
    # reached it, a detour would cost more online for its approach, not for its band
    definition = get_env(env)
    off, on = definition.offline, definition.online
    base = [g.name for g in off.grounds].index(off.base_ground)
    assert off.grounds[base] == on.grounds[base]
    assert on.base_ground == off.base_ground
