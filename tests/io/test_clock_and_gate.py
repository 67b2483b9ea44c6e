"""The clock splitter (a bag's log times in file order to clock segments) and the odometry gate
(outliers dropped, a relocalisation followed), on their own."""

from __future__ import annotations

import pytest

from arte.core.types import Pose
from arte.io.salvage import ClockSplitter
from arte.io.stream import RELOCALISE_AFTER, PoseGate

S = 1_000_000_000


def test_a_clock_jump_back_makes_a_segment_and_a_lone_glitch_none() -> None:
    split = ClockSplitter(forward_s=5.0)
    order: list[tuple[str, int]] = []
    for k in range(40):  # a, b at 10 Hz for 4 s; c only for the first second, then silent
        order += [("a", 100 * S + k * S // 10), ("b", 100 * S + k * S // 10 + 1)]
        if k < 10 or k > 35:
            order.append(("c", 100 * S + k * S // 10 + 2))
    order.insert(50, ("a", 5000 * S))  # one log time garbled
    for k in range(20):  # the clock stepped back 3 s
        order += [("a", 101 * S + k * S // 10), ("b", 101 * S + k * S // 10 + 1)]
    for topic, t in order:
        split.add(topic, t)
    split.finish()
    assert split.segments == 2 and split.glitches == 1
    (jump,) = split.jumps
    assert jump.step_s == pytest.approx(-2.9, abs=0.01)
    assert split.segment_of[50] == -1
    segs = dict.fromkeys(("a", "b", "c"), 0)
    for (topic, _), seg in zip(order, split.segment_of, strict=True):
        if seg >= 0:
            assert seg >= segs[topic]  # a topic never goes back to an earlier segment
            segs[topic] = seg
    assert segs == {"a": 1, "b": 1, "c": 0}  # c's silence of 2.5 s was no jump


def test_a_clock_jump_forward_past_every_topic_makes_a_segment() -> None:
    split = ClockSplitter(forward_s=5.0)
    for t in [0, 1, 2, 1000, 1001, 1002]:
        split.add("a", t * S)
    split.finish()
    assert split.segments == 2 and split.segment_of == [0, 0, 0, 1, 1, 1]


def _pose(x: float, t: float) -> Pose:
    return Pose((x, 0.0, 0.0), stamp_s=t)


def test_the_gate_drops_an_outlier_and_follows_a_relocalisation() -> None:
    gate = PoseGate(max_speed_mps=5.0, slack_m=2.0, max_dt_s=5.0)
    taken = [gate.accept(_pose(0.02 * k, 0.02 * k)) for k in range(10)]
    assert all(taken)
    assert not gate.accept(_pose(5e6, 0.2))  # one glitch
    assert gate.accept(_pose(0.21, 0.22))  # and back on track
    # the odom frame moved by 50 m for good: dropped RELOCALISE_AFTER times, then followed
    got = [gate.accept(_pose(50.0 + 0.02 * k, 0.24 + 0.02 * k)) for k in range(10)]
    assert got == [False] * RELOCALISE_AFTER + [True] * (10 - RELOCALISE_AFTER)
    assert gate.dropped == 1 + RELOCALISE_AFTER and gate.relocalised == 1
    # outliers that disagree with each other are never followed
    gate = PoseGate()
    gate.accept(_pose(0.0, 0.0))
    wild = [gate.accept(_pose(1000.0 * (-1) ** k * (k + 1), 0.02 * (k + 1))) for k in range(20)]
    assert not any(wild) and gate.relocalised == 0
