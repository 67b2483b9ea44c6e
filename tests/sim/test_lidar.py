"""LiDAR: ranges on flat ground match the geometry within the noise; the numba caster gives the
same returns as MuJoCo's mj_multiRay on the ray-only meshes; the robot never sees itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arte.sim import LidarConfig, SimWorld, make_world

pytestmark = pytest.mark.sim


def test_flat_ground_ranges_match_geometry(flat: SimWorld) -> None:
    flat.reset()
    out = flat.step((0.0, 0.0))
    assert out.scan is not None and flat.last_lidar_pose is not None
    assert out.scan.frame == "lidar"
    pts = out.scan.points.astype(np.float64)
    rng = np.linalg.norm(pts, axis=1)
    rot = flat.last_lidar_pose.rotation_matrix()
    world_dir = (pts / rng[:, None]) @ rot.T
    z0 = flat.last_lidar_pose.position[2]
    ground = world_dir[:, 2] < -0.01
    expected = (0.0 - z0) / world_dir[ground, 2]
    residual = rng[ground] - expected
    sigma = flat.config.lidar.range_noise_m
    assert ground.sum() > 5000
    assert abs(residual.mean()) < 0.2 * sigma
    assert residual.std() == pytest.approx(sigma, rel=0.15)
    # world points lie on the plane z = 0 within the noise
    zw = out.scan.to_world(flat.last_lidar_pose).points[:, 2]
    assert np.abs(zw).max() < 6 * sigma
    # nothing closer than the chassis corners: the robot does not see itself
    assert rng.min() > 0.9
    # beams at or above the horizon hit nothing on a plane
    assert not np.any(world_dir[:, 2] > 0.01)


def test_numba_caster_matches_mujoco_multiray() -> None:
    exact = LidarConfig(range_noise_m=0.0, dropout_prob=0.0)
    clouds = {}
    for caster in ("mujoco", "numba"):
        w = make_world("env3", "offline", 1, lidar=dataclasses.replace(exact, caster=caster))
        for _ in range(6):
            w.step((0.8, 0.2))
        cloud = w.lidar.scan(w.physics).cloud
        clouds[caster] = (cloud.points, w.last_scan_labels.copy())
    (pm, lm), (pn, ln) = clouds["mujoco"], clouds["numba"]
    assert len(pm) == len(pn) > 5000
    np.testing.assert_allclose(pn, pm, atol=1e-3)
    np.testing.assert_array_equal(ln, lm)
    assert lm.sum() > 1000  # many vegetation returns compared


def test_scan_rate_and_dropouts(flat: SimWorld) -> None:
    flat.reset()
    scans = sum(flat.step((0.5, 0.0)).scan is not None for _ in range(40))  # 2 s
    assert scans == 20
    assert flat.stats.lidar_dropouts > 0
