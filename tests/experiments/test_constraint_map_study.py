"""The constraint map against the simulator's truth (docs/constraint_map.md): the full study is
slow (nine scripted drives, minutes); the default run checks the scoring on one short drive."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from arte.experiments.constraint_map import (
    ConstraintStudy,
    RunResult,
    measure_run,
    stored_runs,
    study_specs,
    summarise,
)
from arte.sweep import run_study as run_on_engine


def run_cm(
    envs: Any, seeds: Any, out: Path, progress: Any = None, report: Any = None, **kw: Any
) -> tuple[list[RunResult], dict[str, dict[str, float]]]:
    """The study as its command runs it: its runs and their summary."""
    specs = study_specs(envs, seeds, **kw)
    done = run_on_engine(ConstraintStudy(Path(out), "", progress), specs, progress=False,
                         report=report)  # fmt: skip
    runs = stored_runs(done, specs)
    return runs, summarise(runs)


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
    _, summary = run_cm(("env1", "env2", "env3"), (0, 1, 2), tmp_path, progress=None)
    assert (tmp_path / "constraint_map.md").exists()
    for env in ("env1", "env2", "env3"):
        assert summary[env]["precision"] >= 0.8, (env, summary[env])
    assert summary["all"]["recall"] >= 0.95, summary["all"]


# ---- issue 31: the study resumes ----------------------------------------------------------------
SHORT = {"max_time_s": 3.0, "snapshot_every": 2}


def test_finished_runs_are_kept_reused_and_never_lost_to_a_bad_argument(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from arte.core.errors import InputError
    from arte.experiments.constraint_map import study_specs

    out = tmp_path / "cm"
    lines: list[str] = []
    results, _ = run_cm(["env1"], [0], out, progress=lines.append, **SHORT)
    (spec,) = study_specs(["env1"], [0], **SHORT)
    record = out / "runs" / f"{spec.key()}.json"
    stored = record.read_bytes()
    assert len(lines) == 1 and len(results) == 1
    assert "1 of 1 runs finished." in (out / "constraint_map.md").read_text()
    # an unknown env is refused before anything runs or is written: env1's run stays
    report = (out / "constraint_map.md").read_bytes()
    with pytest.raises(InputError, match="env9"):
        run_cm(["env1", "env9"], [0], out, progress=lines.append, **SHORT)
    assert record.read_bytes() == stored and (out / "constraint_map.md").read_bytes() == report
    # the same study again reuses the finished run (nothing driven), the report rewritten
    again, summary = run_cm(["env1"], [0], out, progress=lines.append, **SHORT)
    assert len(lines) == 1 and record.read_bytes() == stored
    assert again[0].to_json() == results[0].to_json() and summary["all"]["runs"] == 1
    # another setting is another run, stored beside it
    other = study_specs(["env1"], [0], **{**SHORT, "max_time_s": 2.0})[0]
    assert other.key() != spec.key()


_KILLED = """
import sys
from pathlib import Path
from arte.experiments.constraint_map import ConstraintStudy, study_specs
from arte.sweep import run_study
specs = study_specs(["env1", "env2"], [0], max_time_s=3.0, snapshot_every=2)
run_study(ConstraintStudy(Path(sys.argv[1])), specs, progress=False)
"""


@pytest.mark.timeout(600)
def test_a_killed_study_reports_what_is_missing_and_a_rerun_completes_it(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import subprocess
    import sys
    import time

    from arte.experiments.constraint_map import study_specs

    out = tmp_path / "cm"
    first, second = study_specs(["env1", "env2"], [0], **SHORT)
    proc = subprocess.Popen([sys.executable, "-c", _KILLED, str(out)])
    record = out / "runs" / f"{first.key()}.json"
    deadline = time.monotonic() + 400
    while not record.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.kill()  # kill -9 once the first run is stored
    proc.wait()
    assert record.exists()
    md = (out / "constraint_map.md").read_text()
    assert f"- {second.key()}: not run yet" in md and "of 2 runs finished" in md
    lines: list[str] = []
    results, _ = run_cm(["env1", "env2"], [0], out, progress=lines.append, **SHORT)
    assert [r.env for r in results] == ["env1", "env2"]
    assert len(lines) == 1 and lines[0].startswith("env2")  # env1 reused, env2 driven
    md = (out / "constraint_map.md").read_text()
    assert "2 of 2 runs finished." in md and "not run yet" not in md
