from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core import GridSpec, ImuBatch, InputError, PointCloud, Pose, atomic_write_text


def test_pose_rpy_round_trip() -> None:
    p = Pose.from_xyz_rpy(1, 2, 3, 0.1, -0.2, 2.5, stamp_s=4.0)
    assert p.rpy == pytest.approx((0.1, -0.2, 2.5), abs=1e-12)
    r = p.rotation_matrix()
    assert np.allclose(r @ r.T, np.eye(3))
    # Yaw of 90 degrees sends body x to world y.
    q = Pose.from_xyz_rpy(0, 0, 0, yaw_rad=math.pi / 2)
    assert np.allclose(q.transform_points(np.array([[1.0, 0, 0]])), [[0, 1, 0]], atol=1e-6)


def test_pose_rejects_bad_values() -> None:
    with pytest.raises(InputError, match="finite"):
        Pose((0.0, math.nan, 0.0))
    with pytest.raises(InputError, match="non-zero"):
        Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="3 position"):
        Pose((0.0, 0.0), (1.0, 0.0, 0.0, 0.0))  # type: ignore[arg-type]


def test_pointcloud_validation_names_what_was_given() -> None:
    with pytest.raises(InputError, match=r"float32, got float64"):
        PointCloud(np.zeros((4, 3)))
    with pytest.raises(InputError, match=r"\(N, 3\), got \(4, 2\)"):
        PointCloud(np.zeros((4, 2), np.float32))
    with pytest.raises(InputError, match="numpy array, got list"):
        PointCloud([[0, 0, 0]])  # type: ignore[arg-type]
    pc = PointCloud(np.ones((5, 3), np.float32), "lidar", 1.0)
    w = pc.to_world(Pose.from_xyz_rpy(1, 0, 0))
    assert w.frame == "world" and np.allclose(w.points[:, 0], 2.0)


def test_imu_batch_lengths_must_agree() -> None:
    with pytest.raises(InputError, match="same length"):
        ImuBatch(np.zeros(3), np.zeros((2, 3), np.float32), np.zeros((3, 3), np.float32))
    b = ImuBatch(np.arange(3.0), np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
    assert len(ImuBatch.concatenate([b, b])) == 6
    assert len(ImuBatch.empty()) == 0


def test_gridspec_index_round_trip(rng: np.random.Generator) -> None:
    spec = GridSpec(0.05, (400, 400), (-10.0, -10.0))
    xy = rng.uniform(-9.99, 9.99, (1000, 2))
    rc = spec.world_to_index(xy)
    assert spec.contains(rc).all()
    back = spec.index_to_world(rc)
    assert np.abs(back - xy).max() <= 0.025 + 1e-9
    assert not spec.contains(spec.world_to_index(np.array([[10.01, 0.0]]))).any()
    with pytest.raises(InputError):
        GridSpec(0.0, (400, 400), (-10.0, -10.0))
    c = GridSpec.centered((3.02, -1.0), 20.0, 0.05)
    assert c.shape == (400, 400)
    assert c.center_xy == pytest.approx((3.0, -1.0), abs=0.05)


def test_atomic_write_replaces_whole_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "a" / "f.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    assert [q.name for q in p.parent.iterdir()] == ["f.txt"]
