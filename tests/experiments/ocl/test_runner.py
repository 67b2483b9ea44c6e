from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import arte.experiments.ocl.report as report
import arte.experiments.ocl.run as run
from arte.cli.main import app
from arte.core.errors import ConfigError, InputError
from arte.experiments.ocl import OclRun, RunSpec, run_one, sweep_specs
from arte.experiments.ocl.datasets import LabelledImages
from arte.experiments.ocl.run import forgetting, store
from arte.experiments.ocl.stream import build_stream
from tests.experiments.ocl._study import run_table3

QUICK = {"max_tasks": 2, "nf": 4, "train_per_task": 20, "test_per_task": 20}


def _labelled(n_train=200, n_test=50):
    rng = np.random.default_rng(0)
    return LabelledImages(
        "toy",
        rng.random((n_train, 1, 8, 8)).astype(np.float32),
        rng.integers(0, 3, n_train),
        rng.random((n_test, 1, 8, 8)).astype(np.float32),
        rng.integers(0, 3, n_test),
        3,
    )


def test_stream_has_ten_disjoint_tasks_of_rising_corruption():
    data = _labelled()
    stream = build_stream(data, "noise", seed=0)
    assert len(stream.tasks) == 10 and stream.n_train == 200
    sev = [t.severity for t in stream.tasks]
    assert sev == sorted(sev) and sev[0] == 0.0
    assert sum(t.x_test.shape[0] for t in stream.tasks) == 50
    # task 0 is clean: its images are exactly some of the originals, each used once
    t0 = stream.tasks[0].x_train.reshape(20, -1)
    orig = data.x_train.reshape(200, -1)
    assert all((orig == row).all(axis=1).sum() == 1 for row in t0)
    again = build_stream(data, "noise", seed=0)
    np.testing.assert_array_equal(stream.tasks[5].x_train, again.tasks[5].x_train)
    other = build_stream(data, "noise", seed=1)
    assert not np.array_equal(stream.tasks[5].x_train, other.tasks[5].x_train)
    assert len(build_stream(data, "blur", seed=0, max_tasks=2).tasks) == 2
    with pytest.raises(ConfigError):
        build_stream(data, "fog", seed=0)


def test_forgetting():
    acc = np.array([[0.9, 0.1, 0.0], [0.5, 0.8, 0.1], [0.6, 0.4, 0.9]])
    # task 0: best 0.9, final 0.6; task 1: best 0.8, final 0.4
    assert forgetting(acc) == pytest.approx((0.3 + 0.4) / 2)
    assert forgetting(np.array([[0.5]])) == 0.0


def test_specs_are_seed_major_and_keys_unique():
    specs = sweep_specs("mnist5k", ["noise", "blur"], [100, 1000], ["er", "mir", "eru"], 3)
    assert len(specs) == 36
    assert [s.seed for s in specs[:12]] == [0] * 12 and specs[12].seed == 1
    assert len({s.key() for s in specs}) == 36
    assert "lam" in specs[2].key() and "lam" not in specs[0].key()
    with pytest.raises(ConfigError):
        sweep_specs("mnist5k", ["noise"], [100], ["sgd"], 1)


def test_run_one_writes_its_result(tmp_path):
    spec = RunSpec("mnist5k", "occlusion", 20, "eru", 0, **QUICK)
    res = run_one(spec, tmp_path)
    saved = json.loads((tmp_path / "runs" / f"{spec.key()}.json").read_text())
    assert saved == res
    acc = np.asarray(res["accuracy_matrix"])
    assert acc.shape == (2, 2) and ((acc >= 0) & (acc <= 1)).all()
    assert res["final_accuracy"] == pytest.approx(acc[-1].mean())
    assert res["samples_per_s"] > 0 and res["steps"] == 4 and res["mean_penalty"] > 0


def test_sweep_resumes_and_tabulates(tmp_path, monkeypatch):
    specs = sweep_specs("mnist5k", ["noise"], [20], ["er", "mir"], 2, **QUICK)
    calls = []
    real = run.run_one

    def counting(spec, out=None):
        calls.append(spec.key())
        return real(spec, out)

    monkeypatch.setattr(run, "run_one", counting)
    results = run_table3(specs, tmp_path, workers=1, command="arte bench ocl ...", progress=False)
    assert len(results) == 4 and len(calls) == 4
    victim = specs[3]
    (tmp_path / "runs" / f"{victim.key()}.json").unlink()
    calls.clear()
    run_table3(specs, tmp_path, workers=1, command="arte bench ocl ...", progress=False)
    assert calls == [victim.key()]  # only the missing run is redone
    table = (tmp_path / "table3_mnist5k.md").read_text()
    assert "Runs finished: 4 of 4" in table and "n=2" in table and "| MIR |" in table
    summary = json.loads((tmp_path / "results.json").read_text())
    assert summary["finished_runs"] == 4 and len(summary["runs"]) == 4
    # a run stored with other settings under the same key is recomputed, with a message
    bad = tmp_path / "runs" / f"{specs[0].key()}.json"
    good = json.loads(bad.read_text())
    bad.write_text(json.dumps({**good, "spec": {"lr": 9}}))
    calls.clear()
    run_table3(specs, tmp_path, workers=1, progress=False)
    assert calls == [specs[0].key()]
    assert json.loads(bad.read_text())["spec"] == specs[0].identity()


def test_partial_table_shows_seeds_per_cell(tmp_path):
    specs = sweep_specs("mnist5k", ["noise"], [20], ["er"], 2, **QUICK)
    run_table3(specs[:1], tmp_path, workers=1, progress=False)
    table = report.render_table(specs, store(tmp_path).finished(specs), "cmd")
    assert "Runs finished: 1 of 2" in table and "(n=1)" in table


def test_cli_ocl(tmp_path):
    args = ["bench", "ocl", "--out", str(tmp_path), "--corruption", "blur", "--memory", "20"]
    args += ["--methods", "er", "--seeds", "1", "--max-tasks", "2", "--nf", "4"]
    args += ["--train-per-task", "20", "--test-per-task", "20"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "1/1 runs finished" in res.output
    assert (tmp_path / "table3_mnist5k.md").is_file()


def test_run_one_on_core50_ni_fixture(tmp_path):
    from tests.experiments.ocl.test_datasets import _write_core50

    root = tmp_path / "core50"
    root.mkdir()
    _write_core50(root)
    spec = RunSpec("core50_ni", "none", 10, "mir", 0, nf=4, data_root=str(root))
    res = run_one(spec, tmp_path / "out")
    acc = np.asarray(res["accuracy_matrix"])
    assert acc.shape == (3, 3) and res["steps"] == 3  # 3 training batches of 10 images
    assert np.allclose(acc, acc[:, :1])  # one shared test set
    with pytest.raises(ConfigError):
        run_one(RunSpec("core50_ni", "noise", 10, "er", 0, nf=4, data_root=str(root)))


def test_paired_differences_match_by_seed():
    specs = sweep_specs("mnist5k", ["noise"], [20], ["er", "eru"], 3, **QUICK)
    acc = {("er", 0): 0.5, ("eru", 0): 0.6, ("er", 1): 0.7, ("eru", 1): 0.6, ("er", 2): 0.4}
    results = {
        s.key(): {"final_accuracy": acc[(s.method, s.seed)]}
        for s in specs
        if (s.method, s.seed) in acc
    }
    lines = "\n".join(report.paired_lines(specs, results, report.table3_cell))
    # seeds 0 and 1 are paired (+10, -10 points); seed 2 has no ERU run and is left out
    assert "| noise 20 | +0.00 n=2 |" in lines
    assert "over all 2 pairs: +0.00 points (standard error 10.00)" in lines
    assert "higher in 1, lower in 1, equal in 0" in lines


def test_the_typed_record_gives_back_the_stored_json(tmp_path):
    spec = RunSpec("mnist5k", "noise", 20, "er", 0, **QUICK)
    res = run_one(spec, tmp_path)
    stored = json.loads((tmp_path / "runs" / f"{spec.key()}.json").read_text())
    assert json.dumps(OclRun.from_json(stored).to_json()) == json.dumps(stored) == json.dumps(res)
    with pytest.raises(InputError, match="OclRun: no 'key'"):
        OclRun.from_json({"version": 1})
