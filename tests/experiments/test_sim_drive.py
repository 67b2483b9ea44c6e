"""ARTE fed by the simulator: samples from a real (MuJoCo) drive."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from arte.pipeline import Arte, ArteConfig
from arte.runners.tour import PurePursuit, drive, robot_geometry
from arte.sim import Rock
from tests.sim.conftest import flat_world


def test_samples_over_rocks_feel_harsher_than_flat_ground() -> None:
    rocks = tuple(Rock(x, 0.28, 0.3, 0.08) for x in np.arange(1.0, 8.0, 0.9))
    world = flat_world(rocks=rocks)
    geo = robot_geometry(world)
    cfg = ArteConfig(method="mean")
    cfg = replace(cfg, robot=geo)
    arte = Arte(cfg)
    log = drive(world, arte, [(-10.0, 0.0), (11.0, 0.0)], speed_mps=0.8)
    assert log.reason in ("path_end", "goal")
    samples = arte.recent_samples()
    # samples are in the odom frame (its origin: the start); the rocks are placed in the world
    at = world.odom_origin.transform_points(np.array([[s.x, s.y, 0.0] for s in samples]))
    xs = at[:, 0].astype(np.float64)
    costs = np.array([s.cost for s in samples])
    on_rocks = costs[(xs > 1.5) & (xs < 7.5)]
    flat = costs[(xs < -1.0) | (xs > 9.5)]
    assert on_rocks.size >= 10 and flat.size >= 10
    assert np.median(on_rocks) > 2.0 * np.median(flat)
    # The LiDAR saw the rocks: their patches carry height, where flat ground has none.
    patches = np.stack([s.patch for s in samples])
    assert patches[(xs > 1.5) & (xs < 7.5), 0].mean() > 3 * patches[xs < -1.0, 0].mean() + 1e-3


def test_path_follower_reaches_the_end_of_an_l_shaped_path() -> None:
    world = flat_world()
    follower = PurePursuit([(-10.0, 0.0), (-4.0, 0.0), (-4.0, 5.0)], speed_mps=0.8)
    pose = world.pose
    for _ in range(600):
        cmd = follower.command(pose)
        if cmd is None:
            break
        pose = world.step(cmd).true_pose
    assert cmd is None
    assert np.hypot(pose.position[0] + 4.0, pose.position[1] - 5.0) < 0.7
