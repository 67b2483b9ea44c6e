"""The search on the sweep engine: both phases, the report, resume, a failed run; a constructed
run function for the protocol, and tiny real runs of both benchmarks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import arte.experiments.eru_search.report as report
import arte.experiments.ocl.run as ocl_run
from arte.experiments.eru_search import SearchPlan, SearchState, Table3, Terrain, run_search
from arte.experiments.ocl import RunSpec
from arte.sweep import SweepError
from tests.experiments._terrain_cache import _write_cache

QUICK = {"max_tasks": 2, "nf": 4, "train_per_task": 10, "test_per_task": 10}
BENCH = Table3(corruptions=("noise",), confirm_memory=(100, 1000), **QUICK)
PLAN = SearchPlan("table3", lambdas=(1e-4, 1e-2), taus=(2.0,), confirm_seeds=(10, 11, 12))


def _accuracy(spec: RunSpec) -> float:
    """ERU at λ = 1e-2 is 2 points above ER (± a little by seed and cell), MIR 0.5."""
    wiggle = 0.002 * ((spec.seed + len(spec.corruption) + spec.memory // 100) % 3)
    base = 0.8 + 0.01 * (spec.seed % 3)
    if spec.method == "er":
        return base
    if spec.method == "eru" and spec.eru_lambda == 1e-2:
        return base + 0.02 + wiggle
    return base + 0.005


drawn: list[int] = []
"""The results each heat map was drawn from (their count), in order."""


def _record(spec: RunSpec) -> dict:
    return {"final_accuracy": _accuracy(spec), "mean_penalty": spec.eru_lambda * 1000}


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Table III's run function replaced by `_accuracy` (no data read, the heat map a stub
    that counts its drawings in `drawn`); the keys it ran, in order."""
    seen: list[str] = []

    def fake(spec: RunSpec) -> dict:
        seen.append(spec.key())
        return _record(spec)

    def draw(plan: SearchPlan, state: SearchState, path: Path) -> Path:
        drawn.append(len(state.results))
        path.write_bytes(b"\x89PNG stub")
        return path

    drawn.clear()
    monkeypatch.setattr(ocl_run, "run_one", fake)
    monkeypatch.setattr(Table3, "check_data", lambda self, specs: None)
    monkeypatch.setattr(report, "heat_map", draw)
    return seen


def test_both_phases_the_report_and_resume(calls: list[str], tmp_path: Path) -> None:
    lines: list[str] = []
    state = run_search(
        PLAN, BENCH, tmp_path, command="arte experiment eru-search", say=lines.append
    )
    assert len(calls) == len(state.keys) == 4 * 1 * 2 + 4 * 2 * 3  # phase 1, phase 2
    assert state.selected is not None and state.selected.arm.setting == (1e-2, 2.0)
    assert lines[0].startswith("phase 1 (selection, seeds 0, 1): 8 runs, 0 stored")
    assert lines[1].startswith("[1/8] mnist5k-noise-m1000-er-s0") and "[8/8]" in lines[8]
    assert lines[9].startswith("selected λ=0.01, τ=2") and "phase 2" in lines[9]
    assert sum(line.startswith("[") for line in lines) == 32
    assert lines[-2].startswith("ERU at λ=0.01, τ=2 beats ER on the confirmation seeds")
    md = (tmp_path / "eru_search.md").read_text()
    assert "Phase 1 (selection): 8 of 8 runs finished. Phase 2 (confirmation): 24 of 24" in md
    assert "selection 0, 1 (the setting is chosen on these); confirmation 10–12" in md
    assert "**Selected: λ = 0.01, τ = 2**" in md and "| 0.01 | **" in md
    assert "**ERU at λ=0.01, τ=2 beats ER on the confirmation seeds (10–12" in md
    assert "| ERU λ=0.0001 τ=2 | " in md  # the old default runs beside the selection
    assert "Runs without a result" not in md and md.rstrip().endswith("```")
    assert "arte experiment eru-search" in md
    doc = json.loads((tmp_path / "eru_search.json").read_text())
    assert doc["phase1"]["selected"] == {"lambda": 0.01, "tau": 2.0}
    assert doc["phase2"]["complete"] and doc["total_runs"] == 32 and doc["not_run"] == []
    first = doc["phase2"]["comparisons"][0]
    assert (first["new"], first["other"], first["n"]) == ("ERU λ=0.01 τ=2", "ER", 6)
    assert first["mean"] == pytest.approx(2.2, abs=0.3) and first["higher"] == 6
    er = doc["phase2"]["final_accuracy"]["ER"]["noise 100"]
    assert er["n"] == 3 and er["mean"] == pytest.approx(81.0)  # seeds 10-12: 81, 82, 80 %
    assert drawn == list(range(9))  # before each phase-1 run and after the last; not in phase 2
    # resume: nothing runs again; a lost record is the only run
    calls.clear()
    run_search(PLAN, BENCH, tmp_path)
    assert calls == []
    lost = state.phase2[5].key()
    (tmp_path / "runs" / f"{lost}.json").unlink()
    run_search(PLAN, BENCH, tmp_path)
    assert calls == [lost]


def test_a_failed_selection_run_keeps_phase_2_from_starting(
    calls: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = ocl_run.run_one

    def failing(spec: RunSpec) -> dict:
        if spec.method == "eru" and spec.eru_lambda == 1e-2 and spec.seed == 1:
            raise RuntimeError("boom")
        return fake(spec)

    monkeypatch.setattr(ocl_run, "run_one", failing)
    with pytest.raises(SweepError):
        run_search(PLAN, BENCH, tmp_path, report=lambda msg: None)
    md = (tmp_path / "eru_search.md").read_text()
    assert "**Phase 1 is incomplete: the selection below is provisional**" in md
    assert "(provisional: phase 1 is incomplete)" in md and "λ = 0.0001, τ = 2**" in md
    assert "Not started: phase 1 is incomplete." in md
    assert "-eru-s1-lr0.03-lam0.01-tau2-T2-nf4-n10x10: failed: RuntimeError: boom" in md
    doc = json.loads((tmp_path / "eru_search.json").read_text())
    assert doc["phase1"]["provisional"] and not doc["phase2"]["started"]
    assert len(doc["failed"]) == 1 and doc["finished_runs"] == 7
    assert not any("-s10-" in p.name for p in (tmp_path / "runs").iterdir())


def test_the_heat_map_of_a_constructed_selection(tmp_path: Path) -> None:
    plan = SearchPlan("table3", lambdas=(1e-4, 1e-3), taus=(0.5, 2.0, 8.0))

    def finished(specs: list[RunSpec]) -> dict:
        return {s.key(): _record(s) for s in specs if s.seed == 0 or s.eru_lambda != 1e-3}

    state = SearchState.build(plan, BENCH, finished)  # λ = 1e-3 lacks seed 1: provisional
    assert not state.phase1_complete and state.phase2 == []
    assert state.selected is not None and state.selected.arm.setting == (1e-4, 0.5)
    png = report.heat_map(plan, state, tmp_path / "map.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_table3_for_real_on_a_tiny_budget(tmp_path: Path) -> None:
    bench = Table3(corruptions=("occlusion",), selection_memory=(20,), confirm_memory=(20,),
                   max_tasks=2, nf=4, train_per_task=20, test_per_task=20)  # fmt: skip
    plan = SearchPlan("table3", lambdas=(1e-3,), taus=(8.0,), selection_seeds=(0,),
                      confirm_seeds=(10,))  # fmt: skip
    state = run_search(plan, bench, tmp_path)
    assert state.phase2_complete and len(state.keys) == 3 + 4
    eru = [r for r in state.results.values() if r["spec"]["method"] == "eru"]
    assert sorted({(r["spec"]["eru_lambda"], r["spec"]["eru_tau"]) for r in eru}) == [
        (1e-4, 2.0), (1e-3, 8.0),
    ]  # fmt: skip
    assert all(len(r["accuracy_matrix"]) == 2 for r in state.results.values())
    md = (tmp_path / "eru_search.md").read_text()
    assert "ERU at λ=0.001, τ=8 " in md and "on the confirmation seeds (10;" in md


def test_terrain_for_real_on_tiny_sample_sets(tmp_path: Path) -> None:
    cache = _write_cache(tmp_path / "cache")
    bench = Terrain(inits=("random",), cache=str(cache))
    plan = SearchPlan("terrain", lambdas=(1e-2,), taus=(2.0,), selection_seeds=(0,),
                      confirm_seeds=(10,))  # fmt: skip
    state = run_search(plan, bench, tmp_path / "out")
    assert state.phase2_complete and len(state.keys) == 3 + 4
    stored = json.loads(next((tmp_path / "out" / "runs").glob("terrain-eru-*lam0.01*")).read_text())
    assert stored["spec"]["eru_lambda"] == 0.01 and stored["spec"]["init"] == "random"
    md = (tmp_path / "out" / "eru_search.md").read_text()
    assert md.startswith("# ERU's λ and τ searched on the terrain stream")
    assert "| random 500 |" in md and "not independent data" in md


def test_a_missing_sample_set_fails_before_any_run(tmp_path: Path) -> None:
    plan = SearchPlan("terrain", lambdas=(1e-2,), taus=(2.0,))
    with pytest.raises(Exception, match="arte sim learnability"):
        run_search(plan, Terrain(cache=str(tmp_path / "none")), tmp_path / "out")
    assert not (tmp_path / "out" / "runs").exists()
