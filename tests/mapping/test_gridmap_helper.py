"""A map with a helper thread (`GridMap.helper`) computes what a map without one does, to the bit:
the ray walk beside the layers, the plane fit beside the copies, the erosion and the mask."""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields

import numpy as np
import pytest

from arte.core import Pose
from arte.core.threads import set_threads
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield


@functools.cache
def _drive(steps: int, seed: int) -> list[tuple[Pose, np.ndarray]]:
    """A curving drive over the demo terrain, one 16-beam scan (world frame) a step."""
    terrain = DemoTerrain(seed, size_m=30.0)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(steps):
        x, y = -3.0 + 0.45 * k, 0.8 * float(np.sin(0.3 * k))
        z = float(terrain(np.array([x]), np.array([y]))[0]) + 0.6
        pose = Pose.from_xyz_rpy(x, y, z, yaw_rad=0.3 * float(np.cos(0.3 * k)), stamp_s=0.1 * k)
        ground = scan_heightfield(terrain, pose, LidarModel(columns=128), rng)
        # a canopy the rays pass under (free-space evidence) and a rock they stop at
        cx, cy = rng.uniform(1.0, 2.0, 300), rng.uniform(1.2, 2.2, 300)
        canopy = np.stack([cx, cy, terrain(cx, cy) + rng.uniform(0.8, 1.0, 300)], -1)
        rx, ry = rng.uniform(3.0, 3.3, 300), rng.uniform(-1.8, -1.5, 300)
        rock = np.stack([rx, ry, terrain(rx, ry) + rng.uniform(0.0, 0.5, 300)], -1)
        out.append((pose, np.concatenate([ground, canopy, rock]).astype(np.float32)))
    return out


def _same(a: object, b: object) -> None:
    for f in fields(a):  # type: ignore[arg-type]
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


@pytest.mark.parametrize("cn", ["planefit", "cell"])
def test_the_helper_changes_only_the_timing(cn: str) -> None:
    cfg = GridMapConfig(size_m=8.0, cn=cn)
    drive = _drive(18, seed=3)
    with ThreadPoolExecutor(1, initializer=set_threads, initargs=(None, 1)) as pool:
        maps = [GridMap(cfg, center_xy=drive[0][0].position[:2]) for _ in range(2)]
        maps[1].helper = pool
        for k, (pose, pts) in enumerate(drive):
            for m in maps:
                m.move_to(pose)  # scrolls: the drive leaves the first map's footprint
                m.mark_traversed(pose, (0.6, 0.4))
                m.insert(pts, robot_z=pose.position[2], origin=pose.position)
            a, b = maps[0].cost_inputs(), maps[1].cost_inputs()
            _same(a.layers, b.layers)
            np.testing.assert_array_equal(a.cn, b.cn)
            np.testing.assert_array_equal(a.lethal, b.lethal)
            assert maps[1].cost_inputs() is b  # cached until the map changes
            assert not b.lethal.flags.writeable and not b.layers.height.flags.writeable
            if k % 6 == 5:  # a mark after the insert (the helper's copy of the evidence is
                # stale then), the layers alone, then the inputs from them
                for m in maps:
                    m.insert(pts[::3], origin=pose.position)
                    m.mark_traversed(pose, (1.2, 0.8))
                _same(maps[0].layers(), maps[1].layers())
                np.testing.assert_array_equal(maps[0].cost_inputs().cn, maps[1].cost_inputs().cn)
        last = maps[0].cost_inputs()
        assert (
            known_share(maps[0]) > 0.05 and last.cn.std() > 0 and last.layers.pass_through.sum() > 0
        )
        assert maps[0].rays_walked == maps[1].rays_walked > 0
        s0, s1 = maps[0].state_dict(), maps[1].state_dict()
        for key, value in s0.items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, s1[key], err_msg=key)
            else:
                assert value == s1[key], key
        # a checkpoint taken with its ray walk still on the helper holds the walk
        maps[1].insert(drive[-1][1], origin=drive[-1][0].position)
        maps[0].insert(drive[-1][1], origin=drive[-1][0].position)
        np.testing.assert_array_equal(
            maps[0].state_dict()["evidence"],  # type: ignore[arg-type]
            maps[1].state_dict()["evidence"],  # type: ignore[arg-type]
        )


def known_share(m: GridMap) -> float:
    return float(m.layers().known.mean())
