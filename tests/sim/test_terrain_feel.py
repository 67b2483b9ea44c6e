"""What the robot feels: a rock gives a vertical-acceleration peak; vegetation is seen by the
LiDAR but passable, with drag and vibration from forces."""

from __future__ import annotations

import numpy as np
import pytest

from arte.sim import Patch, Rock, SimWorld, VegetationType
from tests.sim.conftest import flat_world

pytestmark = pytest.mark.sim


def _vertical(world: SimWorld, seconds: float, speed: float = 0.6) -> tuple[np.ndarray, list]:
    az: list[np.ndarray] = []
    outs = []
    for _ in range(round(seconds / world.config.control_period_s)):
        out = world.step((speed, 0.0))
        az.append(out.imu.linear_acceleration[:, 2])
        outs.append(out)
    return np.concatenate(az), outs


def test_rock_gives_vertical_acceleration_peak() -> None:
    # a low rock under the left wheels (track 0.555 m), climbable
    rock = flat_world(rocks=(Rock(-7.0, 0.28, 0.35, 0.09),))
    plain = flat_world()
    peaks = {}
    for name, w in (("rock", rock), ("flat", plain)):
        w.reset()
        az, outs = _vertical(w, 8.0)
        assert outs[-1].true_pose.position[0] > -6.0  # it drove over
        peaks[name] = float(np.abs(az - 9.81).max())
    assert peaks["rock"] > 3.0 * peaks["flat"]
    assert peaks["rock"] > 3.0


BUSH = VegetationType("bush", height_m=0.6, density=0.8, drag_nspm3=300.0, vibration_npm2=1000.0)


def test_vegetation_seen_by_lidar_yet_passable() -> None:
    world = flat_world(
        vegetation=(BUSH,), patches=(Patch((-6.0, -3.0, 0.0, 3.0), vegetation="bush"),)
    )
    plain = flat_world()
    world.reset()
    out = world.step((0.0, 0.0))
    assert out.scan is not None and world.last_lidar_pose is not None
    pts = out.scan.to_world(world.last_lidar_pose).points
    labels = world.last_scan_labels
    veg = pts[labels == 1]
    assert len(veg) > 100  # the LiDAR sees the bush
    assert np.all((veg[:, 0] > -6.6) & (veg[:, 0] < 0.6))
    assert veg[:, 2].max() > 0.4  # well above the ground

    world.reset()
    plain.reset()
    az_veg, outs = _vertical(world, 20.0)
    az_flat, outs_flat = _vertical(plain, 20.0)
    assert outs[-1].true_pose.position[0] > 0.5  # passed through the bush, not stuck
    assert not outs[-1].done
    assert world.stats.vegetation_time_s > 5.0
    # inside the bush (x in [-5, -1]) it shakes more and is held back by the drag
    x = np.repeat([o.true_pose.position[0] for o in outs], 10)
    inside = (x > -5.0) & (x < -1.0)
    assert inside.sum() > 100
    assert az_veg[inside].std() > 2.0 * az_flat.std()
    assert outs[-1].true_pose.position[0] < outs_flat[-1].true_pose.position[0]


def test_soft_ground_damps_the_same_roughness() -> None:
    from arte.sim import (
        GroundType,
        LidarConfig,
        SimConfig,
        SimWorld,
        TerrainParams,
        generate_terrain,
    )
    from arte.sim.probe import felt_cost_map

    places = np.array([(-4.0, 0.0), (0.0, 2.0), (4.0, -2.0)])
    costs = {}
    for name, timeconst, width in (("hard", 0.02, 0.001), ("soft", 0.08, 0.02)):
        ground = GroundType(
            "g", micro_roughness_m=0.015, timeconst_s=timeconst, solimp_width_m=width
        )
        params = TerrainParams(size_m=(30.0, 20.0), grounds=(ground,), base_ground="g")
        config = SimConfig(lidar=LidarConfig(enabled=False))
        world = SimWorld(generate_terrain(params, 0), (-10.0, 0.0, 0.0), (12.0, 0.0), config)
        costs[name] = felt_cost_map(world, places=places)
    # same geometry (same seed), softer contact: the robot feels less
    assert np.all(costs["soft"] < 0.8 * costs["hard"])
