"""The constraint map against the simulator's truth (docs/constraint_map.md): the full study is
slow (nine scripted drives, minutes); the default run checks the scoring on one short drive."""

from __future__ import annotations

import math

import pytest

from arte.experiments.constraint_map import RunResult, measure_run, run_study, summarise


def test_scoring_on_a_short_drive(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = measure_run("env1", 0, max_time_s=4.0, snapshot_every=2)
    assert r.scans > 10 and r.snapshots >= 5
    assert 0.0 <= r.near_tall_m2 <= r.near_obstacle_m2 <= r.lethal_m2
    assert r.on_vegetation_m2 <= r.lethal_m2
    assert 0 <= r.obstacles_detected_strict <= r.obstacles_detected <= r.obstacles_near_path
    s = summarise([r, r])
    assert s["all"]["runs"] == 2 and s["env1"]["obstacles_near_path"] == 2 * r.obstacles_near_path
    if r.lethal_m2 > 0:
        assert math.isclose(s["all"]["precision"], r.precision)


def test_summary_pools_area_and_obstacles() -> None:
    def run(env: str, lethal: float, near: float, n: int, found: int) -> RunResult:
        return RunResult(env, 0, "direct", "evidence", "goal", 1.0, 1.0, 10, 2, lethal, near,
                         near, 0.0, n, found, found - 1)  # fmt: skip

    s = summarise([run("a", 1.0, 1.0, 2, 2), run("a", 3.0, 0.0, 2, 1)])
    assert s["a"]["precision"] == pytest.approx(0.25)
    assert s["a"]["recall"] == pytest.approx(0.75)
    assert s["a"]["recall_strict"] == pytest.approx(0.25)


@pytest.mark.slow
def test_constraint_map_meets_the_issue_21_thresholds(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Issue 21, item 1: over env1-3, seeds 0-2, at least 0.8 of the lethal area lies within
    0.3 m of a rock the robot cannot drive over, and at least 0.95 of the rocks taller than the
    lethal height within 5 m of the driven path are lethal."""
    _, summary = run_study(("env1", "env2", "env3"), (0, 1, 2), tmp_path, progress=None)
    assert (tmp_path / "constraint_map.md").exists()
    for env in ("env1", "env2", "env3"):
        assert summary[env]["precision"] >= 0.8, (env, summary[env])
    assert summary["all"]["recall"] >= 0.95, summary["all"]
