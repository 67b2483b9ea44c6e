"""Alternative routes have different true cost, and the best route changes with the condition
(slow: drives every reference route of every environment in both conditions)."""

from __future__ import annotations

import pytest

from arte.sim import CONDITIONS, ENVIRONMENTS, LidarConfig, make_world
from arte.sim.probe import drive_route, vertical_acc_rms

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@pytest.mark.parametrize("env", sorted(ENVIRONMENTS))
def test_routes_differ_in_true_cost(env: str) -> None:
    best = {}
    for condition in CONDITIONS:
        world = make_world(env, condition, 0, lidar=LidarConfig(enabled=False))
        costs = {}
        for name, route in world.routes.items():
            drive = drive_route(world, route)
            assert drive.completed, (env, condition, name, drive.reason)
            costs[name] = vertical_acc_rms(drive.imu)
        assert max(costs.values()) > 1.2 * min(costs.values()), costs
        best[condition] = min(costs, key=costs.__getitem__)
    assert best["offline"] != best["online"], best
