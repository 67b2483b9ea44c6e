"""`arte experiment eru-search`: every argument checked before anything is written (one line
on stderr, exit 2), the first progress line, and a tiny search with a constructed run."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

import arte.experiments.eru_search.report as report
import arte.experiments.ocl.run as ocl_run
from arte.cli.main import app
from arte.experiments.eru_search import Table3

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--benchmark", "table4"], "unknown benchmark 'table4'"),
        (["--lambdas", ""], "--lambdas: needs at least one number"),
        (["--lambdas", "1e-3,abc"], "--lambdas: 'abc' is not a number"),
        (["--lambdas", "-1"], "must be >= 0"),
        (["--taus", "0"], "must be > 0"),
        (["--taus", "2,2"], "repeats a value"),
        (["--selection-seeds", "0,5"], "the project chooses settings on seeds 0-4"),
        (["--confirm-seeds", "10,9"], "never uses seeds 5-9"),
        (["--selection-seeds", "1", "--confirm-seeds", "1,10"], "both selection and"),
        (["--workers", "0"], "--workers: 0 must lie in"),
        (["--workers", "two"], "--workers: 'two' is not an integer"),
        (["--memory", "x"], "--memory: 'x' is not an integer"),
        (["--lr", "-0.1"], "--lr: expected one positive number"),
        (["--inits", "off"], "--inits is an option of the terrain benchmark"),
        (["--benchmark", "terrain", "--nf", "4"], "--nf is an option of table3"),
        (["--benchmark", "terrain", "--inits", "warm"], "unknown 'warm'"),
        (["--max-tasks", "11"], "--max-tasks: 11 must lie in"),
        (["--corruptions", "noise,rain"], "unknown 'rain'"),
        (["--benchmark", "terrain", "--corruptions", "noise"], "--corruptions is an option of"),
    ],
)
def test_bad_arguments_exit_2_in_one_line_and_write_nothing(
    args: list[str], message: str, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    res = runner.invoke(app, ["experiment", "eru-search", "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines
    assert res.stdout == "" and not out.exists()


def test_a_tiny_search_prints_progress_and_writes_its_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(ocl_run, "run_one", lambda spec: {"final_accuracy": 0.5 + spec.seed / 100})
    monkeypatch.setattr(Table3, "check_data", lambda self, specs: None)  # a fake run reads none
    monkeypatch.setattr(report, "heat_map", lambda plan, state, path: path.write_bytes(b"png"))
    out = tmp_path / "out"
    args = ["experiment", "eru-search", "--out", str(out), "--lambdas", "1e-2", "--taus", "2"]
    args += ["--selection-seeds", "0", "--confirm-seeds", "10,11", "--memory", "20"]
    args += ["--confirm-memory", "20", "--max-tasks", "2", "--nf", "4", "--train-per-task", "10"]
    args += ["--test-per-task", "10"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].startswith("eru-search on table3: phase 1 has 9 runs (1 ERU settings")
    assert lines[1].startswith("phase 1 (selection, seeds 0): 9 runs, 0 stored")
    assert sum(line.startswith("[") for line in lines) == 9 + 2 * 3 * 4
    assert lines[-1] == f"33/33 runs finished; report: {out / 'eru_search.md'}"
    md = (out / "eru_search.md").read_text()
    assert "ERU at λ=0.01, τ=2 does not beat ER on the confirmation seeds (10, 11;" in md
    assert "Command (re-run it to complete or resume the search" in md


def test_reserved_seeds_may_be_allowed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import arte.experiments.eru_search.study as study

    seen = []
    empty = SimpleNamespace(results={}, keys=())
    monkeypatch.setattr(study, "run_search", lambda plan, *a, **k: seen.append(plan) or empty)
    args = ["experiment", "eru-search", "--out", str(tmp_path), "--selection-seeds", "5"]
    res = runner.invoke(app, [*args, "--allow-reserved-seeds"])
    assert res.exit_code == 0, res.output
    assert seen[0].selection_seeds == (5,) and seen[0].reserved_used == [5]
