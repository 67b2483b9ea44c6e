"""`PoseBuffer`: ordering, bounds, interpolation, stamps out of range, a clock step back."""

from __future__ import annotations

import math

import pytest

from arte.core.errors import ConfigError
from arte.core.poses import PoseBuffer
from arte.core.types import Pose


def _pose(t: float, x: float | None = None) -> Pose:
    return Pose((t if x is None else x, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), t)


def test_poses_out_of_order_are_kept_in_stamp_order_ties_by_arrival() -> None:
    buf = PoseBuffer()
    for t in (3.0, 1.0, 2.0, 5.0, 4.0):
        buf.add(_pose(t))
    tie = _pose(2.0, x=20.0)
    buf.add(tie)
    assert [p.stamp_s for p in buf] == [1.0, 2.0, 2.0, 3.0, 4.0, 5.0]
    assert list(buf)[2] is tie  # after the pose of the same stamp that came first
    assert buf.first is not None and buf.first.stamp_s == 1.0
    assert buf.last is not None and buf.last.stamp_s == 5.0


def test_a_full_buffer_drops_its_oldest_even_a_late_old_pose() -> None:
    buf = PoseBuffer(keep=3)
    for t in range(5):
        buf.add(_pose(float(t)))
    assert [p.stamp_s for p in buf] == [2.0, 3.0, 4.0]
    buf.add(_pose(0.5))  # older than everything held: it goes in and straight out
    assert [p.stamp_s for p in buf] == [2.0, 3.0, 4.0]
    buf.add(_pose(2.5))
    assert [p.stamp_s for p in buf] == [2.5, 3.0, 4.0]


@pytest.mark.parametrize("keep", [0, -1, 2.0, True])
def test_a_bad_bound_is_refused(keep: object) -> None:
    with pytest.raises(ConfigError, match="keep"):
        PoseBuffer(keep=keep)  # type: ignore[arg-type]


def test_at_interpolates_between_the_poses_around_the_stamp() -> None:
    buf = PoseBuffer()
    buf.add(_pose(0.0, x=0.0))
    buf.add(_pose(0.1, x=1.0))
    p = buf.at(0.025, max_gap_s=0.2)
    assert p is not None
    assert math.isclose(p.position[0], 0.25) and math.isclose(p.stamp_s, 0.025)
    exact = buf.at(0.1, max_gap_s=0.2)
    assert exact is not None and exact.position[0] == 1.0


def test_stamps_beyond_the_ends_take_the_end_pose_within_the_gap_else_none() -> None:
    buf = PoseBuffer()
    assert buf.at(1.0, max_gap_s=0.2) is None and buf.latest_at(1.0) is None
    buf.add(_pose(1.0))
    buf.add(_pose(2.0))
    assert buf.at(0.9, max_gap_s=0.2) is buf.first
    assert buf.at(2.15, max_gap_s=0.2) is buf.last
    assert buf.at(0.7, max_gap_s=0.2) is None
    assert buf.at(2.3, max_gap_s=0.2) is None
    # inside, but the two poses around the stamp are more than twice the gap apart
    assert buf.at(1.5, max_gap_s=0.2) is None
    assert buf.at(1.5, max_gap_s=0.5) is not None


def test_latest_at_holds_the_last_value_at_or_before_the_stamp() -> None:
    buf = PoseBuffer()
    for t in (1.0, 2.0, 3.0):
        buf.add(_pose(t))
    assert [buf.latest_at(t).stamp_s for t in (0.5, 1.0, 2.5, 9.0)] == [1.0, 1.0, 2.0, 3.0]  # type: ignore[union-attr]


def test_queue_operations_pop_drop_and_find_by_stamp() -> None:
    buf = PoseBuffer()
    for t in (1.0, 2.0, 3.0, 4.0):
        buf.add(_pose(t))
    assert buf.first_stamp_from(2.5) == 3.0 and buf.first_stamp_from(3.0) == 3.0
    assert buf.first_stamp_from(4.5) is None
    assert buf.drop_before(2.0) == 1
    assert [p.stamp_s for p in buf.pop_through(3.0)] == [2.0, 3.0]
    assert [p.stamp_s for p in buf] == [4.0] and len(buf) == 1


def test_after_a_clock_step_back_and_clear_only_the_new_clock_counts() -> None:
    buf = PoseBuffer(keep=8)
    for t in (100.0, 100.1, 100.2):
        buf.add(_pose(t, x=50.0))
    buf.clear()  # the owner saw the clock step back (a bag looped)
    assert not buf and buf.at(100.1, max_gap_s=0.2) is None
    buf.add(_pose(0.0, x=0.0))
    buf.add(_pose(0.1, x=1.0))
    p = buf.at(0.05, max_gap_s=0.2)
    assert p is not None and math.isclose(p.position[0], 0.5)
    # without clear a stepped-back pose would sort before the old ones and be looked up there
    stale = PoseBuffer(keep=8)
    for t in (100.0, 100.1):
        stale.add(_pose(t, x=50.0))
    stale.add(_pose(0.0, x=0.0))
    assert stale.first is not None and stale.first.stamp_s == 0.0
