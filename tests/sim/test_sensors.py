"""The sensors: each owns its random stream (changing one sensor's settings leaves the others'
samples as they were), each restarts with `reset`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arte.core.types import Pose
from arte.sim import ImuConfig, LidarConfig, OdomConfig, SimConfig, SimWorld
from arte.sim.physics import stream_rng
from arte.sim.sensors import IMU_STREAM, LIDAR_STREAM, ODOM_STREAM, Imu, Odometry
from tests.sim.conftest import flat_world

pytestmark = pytest.mark.sim

_NOISY_ODOM = OdomConfig(scale_error=0.01, yaw_rate_bias_radps=1e-3)


@pytest.fixture(scope="module")
def base() -> SimWorld:
    return flat_world(odom=_NOISY_ODOM, seed=3)


def _variant(base: SimWorld, **changes: object) -> SimWorld:
    """`base`'s terrain, start and seed (its compiled model), with other SimConfig fields."""
    config = dataclasses.replace(base.config, **changes)  # type: ignore[arg-type]
    return SimWorld(base.terrain, base.start, base.goal, config, base.seed, built=base.built_model)


def _record(world: SimWorld) -> dict[str, np.ndarray]:
    world.reset()
    imu: list[np.ndarray] = []
    scans: list[np.ndarray] = []
    odom: list[list[float]] = []
    truth: list[list[float]] = []
    for k in range(12):
        out = world.step((0.8, 0.3 if k % 4 < 2 else -0.3))
        imu.append(np.hstack([out.imu.linear_acceleration, out.imu.angular_velocity]))
        if out.scan is not None:
            scans.append(out.scan.points)
        odom.extend([*p.position, *p.orientation] for p in out.odom_poses)
        truth.append([*out.true_pose.position, *out.true_pose.orientation])
    return {
        "imu": np.concatenate(imu),
        "scan": np.concatenate(scans),
        "odom": np.array(odom),
        "truth": np.array(truth),
    }


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray], *keys: str) -> None:
    for key in keys:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def _differ(a: dict[str, np.ndarray], b: dict[str, np.ndarray], key: str) -> None:
    assert a[key].shape != b[key].shape or not np.array_equal(a[key], b[key]), key


def test_lidar_settings_leave_imu_and_odometry_as_they_were(base: SimWorld) -> None:
    ref = _record(base)
    lidar = LidarConfig(dropout_prob=0.3, range_noise_m=0.05)
    other = _record(_variant(base, lidar=lidar))
    _same(ref, other, "imu", "odom", "truth")
    _differ(ref, other, "scan")


def test_imu_settings_leave_lidar_and_odometry_as_they_were(base: SimWorld) -> None:
    ref = _record(base)
    imu = ImuConfig(accel_noise_std=0.2, gyro_bias_std=0.01)
    other = _record(_variant(base, imu=imu))
    _same(ref, other, "scan", "odom", "truth")
    _differ(ref, other, "imu")


def test_odometry_settings_leave_imu_and_lidar_as_they_were(base: SimWorld) -> None:
    ref = _record(base)
    other = _record(_variant(base, odom=OdomConfig.wheel()))
    _same(ref, other, "imu", "scan", "truth")
    _differ(ref, other, "odom")


def test_streams_are_the_seeds_and_reset_restarts_them(base: SimWorld) -> None:
    a = _record(base)
    b = _record(base)  # _record resets: the same episode again
    _same(a, b, "imu", "scan", "odom", "truth")
    other = _record(_variant(base))
    _same(a, other, "imu", "scan", "odom", "truth")
    assert len({IMU_STREAM, LIDAR_STREAM, ODOM_STREAM}) == 3


def test_imu_adds_bias_and_noise_from_its_own_stream() -> None:
    config = ImuConfig()
    stamps = np.arange(10) * 0.005
    acc = np.tile([0.0, 0.0, 9.81], (10, 1))
    gyr = np.zeros((10, 3))
    imu = Imu(config, stream_rng(5, IMU_STREAM))
    bias = imu.accel_bias
    first = imu.measure(stamps, acc, gyr)
    assert not np.array_equal(imu.accel_bias, bias)  # the bias walks
    imu.reset(stream_rng(5, IMU_STREAM))
    np.testing.assert_array_equal(imu.accel_bias, bias)
    again = imu.measure(stamps, acc, gyr)
    np.testing.assert_array_equal(first.linear_acceleration, again.linear_acceleration)
    np.testing.assert_array_equal(first.angular_velocity, again.angular_velocity)
    err = first.linear_acceleration - acc
    assert 0 < np.abs(err).max() < 6 * (config.accel_noise_std + config.accel_bias_std)
    silent = ImuConfig(
        accel_noise_std=0.0, gyro_noise_std=0.0, accel_bias_std=0.0, gyro_bias_std=0.0,
        accel_bias_walk=0.0, gyro_bias_walk=0.0,
    )  # fmt: skip
    quiet = Imu(silent, stream_rng(5, IMU_STREAM))
    np.testing.assert_array_equal(
        quiet.measure(stamps, acc, gyr).linear_acceleration, acc.astype(np.float32)
    )


def test_odometry_starts_at_the_origin_of_its_frame() -> None:
    start = Pose((3.0, -2.0, 0.4), (np.cos(0.3), 0.0, 0.0, np.sin(0.3)))
    odo = Odometry(OdomConfig.exact(), stream_rng(0, ODOM_STREAM), start)
    assert odo.origin.position == pytest.approx((3.0, -2.0, 0.0))
    assert odo.origin.yaw_rad == pytest.approx(0.6)
    assert odo.pose.position[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
    assert odo.pose.yaw_rad == pytest.approx(0.0, abs=1e-12)
    # exact odometry integrates the true velocity: 1 s at 1 m/s along the heading
    for _ in range(100):
        odo.integrate(0.6, np.cos(0.6), np.sin(0.6), 0.01)
    moved = Pose((3.0 + np.cos(0.6), -2.0 + np.sin(0.6), 0.4), start.orientation)
    assert odo.publish(moved).position[:2] == pytest.approx((1.0, 0.0), abs=1e-9)
    assert odo.to_world().position == pytest.approx(odo.origin.position, abs=1e-9)


def test_lidar_schedule(base: SimWorld) -> None:
    lidar = base.lidar
    base.reset()
    assert lidar.due(0.0) and lidar.last_pose is None and len(lidar.last_labels) == 0
    lidar.advance()
    assert not lidar.due(0.05) and lidar.due(lidar.period_s)
    scan = lidar.scan(base.physics)
    assert scan.pose is lidar.last_pose and len(scan.cloud) == scan.returns > 1000
    assert scan.rays_cast >= SimConfig().lidar.beams * SimConfig().lidar.azimuths
