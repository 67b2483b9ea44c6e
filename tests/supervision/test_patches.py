from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core import GridSpec, InputError, Pose, RobotGeometry
from arte.supervision import MapHistory, MapSnapshot, cut_wheel_patch

SPEC = GridSpec(0.05, (100, 100), (-2.5, -2.5))


def _index_map() -> tuple[np.ndarray, np.ndarray]:
    """C_n whose channels encode the cell: (row, col, 1)."""
    r, c = np.mgrid[0:100, 0:100].astype(np.float32)
    return np.stack([r, c, np.ones_like(r)]), np.ones((100, 100), bool)


def test_wheel_positions_of_a_known_pose() -> None:
    geo = RobotGeometry(wheelbase_m=0.5, track_m=0.6)
    w = geo.wheel_positions(Pose.from_xyz_rpy(1.0, 2.0, yaw_rad=math.pi / 2))
    # Facing +y: front-left is at +y (forward) and -x (left).
    assert np.allclose(w, [[0.7, 2.25], [1.3, 2.25], [0.7, 1.75], [1.3, 1.75]])


def test_patch_quadrants_are_the_cells_under_each_wheel() -> None:
    cn, known = _index_map()
    geo = RobotGeometry(wheelbase_m=0.5, track_m=0.6)
    pose = Pose.from_xyz_rpy(0.0, 0.0, yaw_rad=0.0)  # facing +x
    wheels = geo.wheel_positions(pose)
    patch, frac = cut_wheel_patch(cn, known, SPEC, wheels, 10)
    assert patch.shape == (3, 10, 10) and frac == 1.0
    for q, (pr, pc) in enumerate([(0, 0), (0, 5), (5, 0), (5, 5)]):
        rc = SPEC.world_to_index(wheels[q : q + 1])[0]
        quad = patch[:, pr : pr + 5, pc : pc + 5]
        # Centre of the quadrant is the wheel's cell; rows and cols run along +y and +x.
        assert quad[0, 2, 2] == rc[0] and quad[1, 2, 2] == rc[1]
        assert np.array_equal(quad[0, :, 0], rc[0] + np.arange(-2, 3))
        assert np.array_equal(quad[1, 0, :], rc[1] + np.arange(-2, 3))
    # Front-left wheel (x = +0.25, y = +0.3) is the top-left quadrant.
    assert patch[1, 2, 2] > patch[1, 7, 2]  # front is further +x than rear
    assert patch[0, 2, 2] > patch[0, 2, 7]  # left is further +y than right


def test_patch_at_the_map_edge_counts_unknown_cells() -> None:
    cn, known = _index_map()
    known[:, 50:] = False
    wheels = np.array([[-1.0, 0.0], [1.0, 0.0], [-1.0, -0.5], [2.49, 2.49]])
    patch, frac = cut_wheel_patch(cn, known, SPEC, wheels, 10)
    # Two wheels on unknown ground, one half outside the map, one fully known.
    assert frac == pytest.approx(0.5)
    assert (patch[:, 0:5, 5:10] == 0).all()
    with pytest.raises(InputError, match="even"):
        cut_wheel_patch(cn, known, SPEC, wheels, 9)
    with pytest.raises(InputError, match=r"\(4, 2\)"):
        cut_wheel_patch(cn, known, SPEC, wheels[:3], 10)


def test_history_returns_newest_snapshot_far_enough_and_before() -> None:
    cn, known = _index_map()
    hist = MapHistory(spacing_m=0.25, keep=10)
    for k in range(8):
        assert hist.add(MapSnapshot(cn, known, SPEC, (0.3 * k, 0.0), float(k)))
    assert not hist.add(MapSnapshot(cn, known, SPEC, (2.15, 0.0), 9.0))  # moved < spacing
    snap = hist.lookup((2.1, 0.0), lookback_m=1.0)
    assert snap is not None and snap.robot_xy[0] == pytest.approx(0.9)
    snap = hist.lookup((2.1, 0.0), lookback_m=1.0, stamp_s=2.5)
    assert snap is not None and snap.stamp_s == 2.0
    assert hist.lookup((0.0, 0.0), lookback_m=5.0) is None


def test_sparse_ring_reaches_further_back_and_lookup_range_finds_the_newest_in_range() -> None:
    cn, known = _index_map()
    hist = MapHistory(spacing_m=0.25, keep=4, far_spacing_m=1.0, far_keep=12)
    for k in range(40):  # 0.25 m apart: 10 m of drive along +x
        hist.add(MapSnapshot(cn, known, SPEC, (0.25 * k, 0.0), float(k)))
    # the dense ring holds the last 1 m, the sparse one every metre back to 0 m
    assert hist.lookup((9.75, 0.0), lookback_m=1.5) is None
    near = hist.lookup_range((10.0, 0.0), 0.0, 0.6)
    assert near is not None and near.stamp_s == 39.0
    far = hist.lookup_range((10.0, 0.0), 6.0, 8.0)
    assert far is not None and 6.0 <= 10.0 - far.robot_xy[0] < 8.0
    assert far.robot_xy[0] == pytest.approx(4.0)  # the newest in range: 4 m, 6 m from the place
    before = hist.lookup_range((10.0, 0.0), 7.5, 9.0, stamp_s=10.0)  # only x <= 2.5
    assert before is not None and before.stamp_s <= 10.0 and before.robot_xy[0] == 2.0
    assert hist.lookup_range((10.0, 0.0), 20.0, 30.0) is None
    assert len(hist) <= 4 + 12  # shared snapshots are counted once
    with pytest.raises(InputError, match="far_keep"):
        MapHistory(far_keep=-1)


def test_a_history_without_a_sparse_ring_keeps_only_the_dense_one() -> None:
    cn, known = _index_map()
    hist = MapHistory(spacing_m=0.25, keep=3)
    for k in range(10):
        hist.add(MapSnapshot(cn, known, SPEC, (0.25 * k, 0.0), float(k)))
    assert len(hist) == 3
    assert hist.lookup_range((2.25, 0.0), 1.0, 5.0) is None
