"""The scripted tour always finishes or says why not (issue 30): the driver backs up when it
stands still, skips a waypoint it cannot reach, and the sample set records which bands it drove."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arte.core.types import Pose
from arte.runners.samples import load_set
from arte.runners.tour import (
    DRIVEN_COVERAGE,
    PurePursuit,
    TourReport,
    band_coverage,
    collect_tour,
)


def _pose(x: float, y: float, yaw: float = 0.0) -> Pose:
    return Pose.from_xyz_rpy(x, y, yaw_rad=yaw)


def test_a_driver_standing_still_backs_up_then_skips_the_waypoint() -> None:
    pp = PurePursuit([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)])
    wedged = _pose(5.0, 0.0)
    commands = [pp.command(wedged, 0.05 * k) for k in range(400)]  # 20 s, never moving
    v = np.array([c[0] for c in commands if c is not None])
    assert (v < 0).any() and (v > 0).any()  # backs up, then drives on
    assert pp.recoveries >= pp.skip_after + 1
    assert pp.skipped >= 1 and pp.segment >= 1  # the unreachable waypoint was given up
    # without the time, the driver never backs up (the old behaviour, for other callers)
    plain = PurePursuit([(0.0, 0.0), (10.0, 0.0)])
    assert all(plain.command(wedged)[0] > 0 for _ in range(100))  # type: ignore[index]


def test_a_moving_driver_never_recovers() -> None:
    pp = PurePursuit([(0.0, 0.0), (20.0, 0.0)])
    for k in range(200):
        cmd = pp.command(_pose(0.04 * k, 0.0), 0.05 * k)  # 0.8 m/s along the path
        assert cmd is not None and cmd[0] > 0
    assert pp.recoveries == 0 and pp.skipped == 0


def test_band_coverage_counts_each_bands_stretch() -> None:
    x = np.linspace(-13, 13, 200)
    north = np.column_stack([x, np.full_like(x, 10.2)])
    half = np.column_stack([x[x < 0], np.zeros((x < 0).sum())])
    cov = band_coverage(np.concatenate([north, half]))
    assert cov["north"] == 1.0 and cov["south"] == 0.0
    assert 0.4 < cov["direct"] < 0.6 < DRIVEN_COVERAGE


def test_tour_report_round_trips_through_json() -> None:
    r = TourReport({"north": 1.0, "direct": 1.0, "south": 0.3}, {"south": "stuck at (1, -10)"},
                   "stuck", 4, 1, 210)  # fmt: skip
    back = TourReport.from_json(json.loads(json.dumps(r.to_json())))
    assert back == r and not back.complete


@pytest.mark.sim
def test_a_short_tour_says_which_bands_it_did_not_drive(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from arte.runners.samples import collect_one

    data, _, report = collect_tour("env1", samples=40, seed=0)
    assert len(data) == 40 and report.samples == 40
    # 40 samples (about 10 m) end before the first band: none was driven, and the report
    # says it was the sample budget, not the robot
    assert set(report.missing) == {"north", "direct", "south"}
    assert report.coverage["north"] < 0.9 and report.end == "samples"
    assert all(w == "sample budget reached first" for w in report.missing.values())
    path = tmp_path / "set.npz"
    collect_one(("env1", "offline", 0, 40, str(path)))
    back = load_set(path, "env1", "offline", 0)
    assert back.tour is not None and back.tour.missing == report.missing
    assert back.first(10).tour == back.tour
