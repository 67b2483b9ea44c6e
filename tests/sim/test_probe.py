"""Ground truth: the probe measures felt cost; offline and online conditions differ on the same
terrain, and the LiDAR cannot see the difference (env1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.types import GridSpec, ImuBatch
from arte.sim import LidarConfig, Rock, make_world
from arte.sim.probe import felt_cost_map, probe_point, probe_world, vertical_acc_rms
from tests.sim.conftest import flat_world

pytestmark = pytest.mark.sim

CENTRE = np.array([(-8.0, 0.5), (-3.0, -0.5), (4.0, 0.8), (9.0, -0.3)])


@pytest.mark.parametrize(
    ("env", "harsher_online"), [("env1", True), ("env2", False), ("env3", False)]
)
def test_offline_and_online_feel_different(env: str, harsher_online: bool) -> None:
    off = felt_cost_map(env, "offline", CENTRE, seed=0)
    on = felt_cost_map(env, "online", CENTRE, seed=0)
    assert np.isfinite(off).all() and np.isfinite(on).all()
    ratio = float(on.mean() / off.mean())
    if harsher_online:
        assert ratio > 1.5
    else:
        assert ratio < 0.8


def test_env1_shift_is_invisible_to_the_lidar() -> None:
    off = make_world("env1", "offline", 0).terrain
    on = make_world("env1", "online", 0).terrain
    np.testing.assert_array_equal(off.smooth_height, on.smooth_height)
    np.testing.assert_array_equal(off.tufts, on.tufts)
    assert not np.array_equal(off.height, on.height)


def test_probe_marks_a_tall_rock_impassable_and_scores_a_grid() -> None:
    world = probe_world(flat_world(rocks=(Rock(2.0, 0.0, 0.9, 0.6),)))
    assert probe_point(world, 2.0, 0.0) == math.inf
    assert probe_point(world, 2.0, 0.0 + 6.0) < 1.0  # flat ground beside it
    spec = GridSpec(1.0, (1, 2), (-4.5, 5.5))
    grid = felt_cost_map(world, places=spec)
    assert grid.shape == (1, 2) and np.isfinite(grid).all()
    assert math.isnan(probe_point(world, 14.5, 0.0))  # too near the edge


def test_measure_is_pluggable() -> None:
    calls: list[int] = []

    def peak(imu: ImuBatch) -> float:
        calls.append(len(imu))
        return float(np.abs(imu.linear_acceleration[:, 2] - 9.81).max())

    world = probe_world(flat_world())
    value = probe_point(world, 0.0, 0.0, measure=peak)
    assert calls and calls[0] > 150  # 1 m at 0.8 m/s, 200 Hz
    assert 0.0 < value < 2.0
    assert math.isnan(vertical_acc_rms(ImuBatch.empty()))


def test_probe_takes_the_learning_layers_c_r() -> None:
    felt_cost = pytest.importorskip("arte.supervision.cost").felt_cost
    world = probe_world(make_world("env2", "offline", 0, lidar=LidarConfig(enabled=False)))
    c_r = probe_point(world, -3.0, -0.5, measure=felt_cost)
    vertical = probe_point(world, -3.0, -0.5)
    assert math.isfinite(c_r) and c_r >= vertical  # C_r adds roll and pitch rates to it
