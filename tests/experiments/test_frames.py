"""One frame, as on a robot: the map, the patches, the samples and the costmap live in the
odometry frame; nothing ARTE receives carries a true pose."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from arte.core.types import Pose
from arte.pipeline import Arte, ArteConfig
from arte.runners.tour import drive, robot_geometry
from arte.sim import OdomConfig, Rock, StepResult
from arte.supervision.patches import cut_wheel_patch
from tests.sim.conftest import flat_world

# Wheel-odometry drift (1 % scale, 1e-3 rad/s yaw-rate bias: 0.3-0.4 m over the 21 m drive),
# and an odom frame 10 m from the world's origin (it starts at the start), so that any mix of
# the two frames shows. (Far larger drift smears any odometry-frame map: a feature is seen from
# 2.7-10 m away, so 5 % of scale error places it 0.1-0.5 m apart from scan to scan.)
DRIFT = OdomConfig.wheel()
ROCKS = tuple(Rock(x, y, 0.35, 0.3) for x, y in ((4.0, 2.6), (6.0, -2.6), (8.0, 2.6)))
BUMPS = tuple(Rock(float(x), 0.28, 0.3, 0.08) for x in np.arange(-6.0, 8.0, 0.9))


def _drive_with_drift() -> tuple[object, Arte, object]:
    world = flat_world(rocks=ROCKS + BUMPS, odom=DRIFT)
    geo = robot_geometry(world)
    cfg = ArteConfig(method="mean")
    arte = Arte(replace(cfg, robot=geo))
    log = drive(world, arte, [(-10.0, 0.0), (11.0, 0.0)], speed_mps=0.8)
    return world, arte, log


@pytest.fixture(scope="module")
def drifted() -> tuple[object, Arte, object]:
    return _drive_with_drift()


def test_nothing_arte_receives_carries_a_true_pose() -> None:
    # What the simulator hands a robot's stack: odometry (odom frame), IMU, a scan in the LiDAR
    # frame; the truth is a separate, named field that drive() never passes on.
    fields = set(StepResult._fields)
    assert "scan_pose" not in fields and "pose" not in fields
    world = flat_world(odom=DRIFT)
    out = world.step((0.8, 0.0))
    assert out.scan is not None and out.scan.frame == "lidar"
    assert all(p.stamp_s <= out.time_s for p in out.odom_poses)
    # The odom frame starts at the start: (0, 0, yaw 0), not the world's (-10, 0).
    assert math.hypot(*out.odom.position[:2]) < 0.1
    assert math.dist(out.true_pose.position[:2], (-10.0, 0.0)) < 0.1


def test_under_drift_the_map_is_in_the_odometry_frame(drifted) -> None:  # type: ignore[no-untyped-def]
    world, arte, log = drifted
    # the drift is real: the odometry placed in the world by its start is off by > 0.5 m
    end_odom = world.odom_origin.compose(log.odom[-1])
    assert math.dist(end_odom.position[:2], log.poses[-1].position[:2]) > 0.15
    lay = arte.map.layers()
    cn = arte.map.nature_cost(lay)
    # The rocks in the map: height-cost peaks, in the odom frame. Mapped to the world with the
    # odom -> world transform known to the simulator, each lies on its true rock; in the raw
    # odom frame they are 10 m off (the odom frame's origin is the start).
    gx, gy = lay.spec.cell_centers()
    true_x = np.array([p.position[0] for p in log.poses])
    for rock in ROCKS:
        # the odom -> world transform of when the robot passed the rock (it drifts on)
        odom_to_world = log.odom_to_world[int(np.argmin(np.abs(true_x - rock.x)))]
        odom_xy = odom_to_world.inverse().transform_points(np.array([[rock.x, rock.y, 0.0]]))[0]
        d = np.hypot(gx - odom_xy[0], gy - odom_xy[1])
        assert np.nanmax(np.where(d < 0.6, cn[0], 0)) > 0.5, rock
        raw = np.hypot(gx - rock.x, gy - rock.y) < 0.6
        assert np.nanmax(np.where(raw & (d > 1.2), cn[0], 0)) < 0.2
    assert arte.scans_unplaced == 0


def test_under_drift_a_samples_patch_is_the_map_under_its_wheels(drifted) -> None:  # type: ignore[no-untyped-def]
    _, arte, _ = drifted
    samples = arte.recent_samples()
    assert len(samples) > 40
    lay = arte.map.layers()
    cn, known = arte.map.nature_cost(lay), lay.known
    aligned = structured = 0
    for s in samples:
        pose = Pose.from_xyz_rpy(s.x, s.y, 0.0, yaw_rad=s.yaw_rad)
        if s.patch[0].max() < 0.1:  # flat: no structure to align
            continue
        if cut_wheel_patch(cn, known, lay.spec, arte.robot.wheel_positions(pose), 10)[1] < 0.95:
            continue  # scrolled out of the final map
        errors = {}
        for dr in range(-3, 4):
            for dc in range(-3, 4):
                wheels = arte.robot.wheel_positions(pose) + 0.05 * np.array([dc, dr])
                patch, _ = cut_wheel_patch(cn, known, lay.spec, wheels, 10)
                errors[(dr, dc)] = float(np.abs(patch[0] - s.patch[0]).mean())
        dr, dc = min(errors, key=errors.__getitem__)
        structured += 1
        aligned += max(abs(dr), abs(dc)) <= 1  # the best alignment is within one cell
    assert structured >= 15
    # (even exact odometry leaves about 1 in 7 off: the map changes after the snapshot)
    assert aligned >= 0.75 * structured


def test_samples_over_the_rocks_see_them_where_the_wheels_are(drifted) -> None:  # type: ignore[no-untyped-def]
    _, arte, log = drifted
    # The truth of where each sample was: the true pose at its stamp.
    stamps = np.array([p.stamp_s for p in log.poses])
    true_xy = np.array([p.position[:2] for p in log.poses])
    hit_true, seen = [], []
    for s in arte.recent_samples():
        k = int(np.clip(np.searchsorted(stamps, s.stamp_s), 0, len(stamps) - 1))
        tx, ty = true_xy[k]
        # a bump under a wheel patch at the true place (heading about 0)
        wheels = arte.robot.wheel_positions(Pose.from_xyz_rpy(tx, ty, 0.0))
        near = any(
            math.hypot(wx - b.x, wy - b.y) < b.radius_m + 0.1 for b in BUMPS for wx, wy in wheels
        )
        hit_true.append(near)
        seen.append(float(s.patch[0].max()))
    hit_true_a, seen_a = np.array(hit_true), np.array(seen)
    assert hit_true_a.sum() >= 10 and (~hit_true_a).sum() >= 10
    assert seen_a[hit_true_a].mean() > 2 * seen_a[~hit_true_a].mean() + 0.05
