"""The terrain OCL study on tiny synthetic sample sets written in the cache's format."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from arte.cli.experiment_terrain import register
from arte.core.errors import ConfigError, InputError
from arte.experiments import terrain_ocl as tocl
from arte.experiments.terrain_ocl import (
    TASKS,
    OnlineScores,
    ReferenceScores,
    TerrainRun,
    TerrainSpec,
    TerrainStudy,
    block_split,
    load_tasks,
    render_report,
    run_one,
    summarize,
    terrain_specs,
    write_terrain_report,
)
from arte.experiments.terrain_ocl import run as tocl_run
from arte.supervision.cost import CostBins
from arte.sweep import SweepError, run_study
from tests._fixtures import _one_thread  # noqa: F401  (an autouse fixture)
from tests.experiments._terrain_cache import N, _write_cache


def run_terrain(specs: list[TerrainSpec], out: Path, **kw: Any) -> dict[str, Any]:
    """The study into `out` on the engine, as the command runs it."""
    return run_study(TerrainStudy(Path(out)), specs, **kw)


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_cache(tmp_path_factory.mktemp("cache"))


def test_split_holds_out_a_contiguous_block_with_a_guard() -> None:
    xy = np.stack([0.25 * np.arange(100), np.zeros(100)], axis=1)
    train, test = block_split(xy, 0.2, -1, 0.0)
    assert test.tolist() == list(range(80, 100)) and train.tolist() == list(range(80))
    train, test = block_split(xy, 0.2, -1, 1.0)  # 1 m = 4 steps: samples 76..79 dropped
    assert train.tolist() == list(range(76)) and test.tolist() == list(range(80, 100))
    train, test = block_split(xy, 0.2, 3, 1.0)  # an inner block: guarded on both sides
    assert test.tolist() == list(range(60, 80))
    assert train.tolist() == [*range(56), *range(84, 100)]
    # a route that comes back to the test block's places: those samples are dropped too
    back = np.concatenate([xy[:80], xy[85:90][::-1], xy[85:100]])[:100]
    train, test = block_split(back, 0.2, -1, 0.5)
    assert not set(train) & set(range(80, 85)) and all(
        np.linalg.norm(back[train][:, None] - back[test][None], axis=-1).min(axis=1) > 0.5
    )
    with pytest.raises(ConfigError):
        block_split(xy, 1.5, 0, 0.0)
    with pytest.raises(InputError):
        block_split(xy[:5], 0.2, 0, 0.0)


def test_seeds_pick_data_and_block(cache: Path) -> None:
    picks = [(s.data_seed, s.test_block) for s in (TerrainSpec("er", k) for k in range(5))]
    assert picks == [(0, 4), (1, 4), (2, 4), (0, 3), (1, 3)]
    tasks = load_tasks(TerrainSpec("er", 3, cache=str(cache)))
    assert [t.name for t in tasks] == [f"{e}-{c}" for e, c in TASKS]
    assert all(t.x_test.shape[0] == N // 5 and t.x_train.shape[0] == N - N // 5 - 8 for t in tasks)
    assert all(t.guarded == 8 for t in tasks)


def test_bins_are_fitted_on_task_0_and_fixed(cache: Path) -> None:
    spec = TerrainSpec("ft", 0, "random", cache=str(cache))
    tasks = load_tasks(spec)
    res = run_one(spec)
    assert res["bins"] == list(CostBins.fit(tasks[0].cost_train, 10).edges)
    # later tasks cost more here: with the task-0 bins their labels pile into high classes
    last = CostBins(tuple(res["bins"])).classify(tasks[-1].cost_train)
    assert np.bincount(last, minlength=10)[-1] > len(last) // 2
    acc = np.asarray(res["accuracy_matrix"])
    assert acc.shape == (6, 6) and res["steps"] == 6 * int(np.ceil(tasks[0].x_train.shape[0] / 10))
    # from Off: the Off model's bins are the same, task 0 is not streamed, row 0 is Off's
    off = run_one(TerrainSpec("ft", 0, "off", cache=str(cache)))
    assert off["bins"] == res["bins"] and off["online_tasks"] == [1, 2, 3, 4, 5]
    assert off["steps"] == res["steps"] - int(np.ceil(tasks[0].x_train.shape[0] / 10))


def test_spec_identity_and_keys() -> None:
    s = TerrainSpec("eru", 2, "off", cache="/x", threads=2)
    assert s.identity() == TerrainSpec("eru", 2, "off").identity()  # cache, threads: not identity
    assert "eru_lambda" not in TerrainSpec("er", 0).identity()
    assert "lr" not in TerrainSpec("gbdt", 0, "none").identity()
    assert len(s.identity()["data"]) == 6 and s.identity()["data"][0].startswith("env1-offline-s2")
    specs = terrain_specs(["ft", "eru"], 2)
    assert len({x.key() for x in specs}) == len(specs) == 2 * (2 * 2 + 2)
    with pytest.raises(ConfigError):
        TerrainSpec("gbdt", 0, "off")
    with pytest.raises(ConfigError):
        terrain_specs(["sgd"], 1)


def _fake(method: str, seed: int, init: str, acc: float, forg: float = 0.0, **fields) -> dict:
    """A stored record of a run with accuracy `acc` on every task and forgetting `forg`
    (`fields`: the spec's other settings)."""
    spec = TerrainSpec(method, seed, init, **fields)
    six = (acc,) * 6
    scores: OnlineScores | ReferenceScores
    if spec.online:
        mat = (six,) * 6
        scores = OnlineScores(
            mat, mat, acc, acc, ((0.1,) * 6,) * 6, 0.1, forg, six, (0.1,) * 6, steps=10,
            samples_per_s=100.0, train_s=1.0, mean_loss_per_task=(1.0,) * 5, mean_ce=3.0,
            mean_penalty=0.01, mean_entropy=1.0, online_tasks=(1, 2, 3, 4, 5),
        )  # fmt: skip
    else:
        scores = ReferenceScores(six, six, (0.1,) * 6, acc, acc, 0.1)
    run = TerrainRun(
        tuple(f"{e}-{c}" for e, c in TASKS), seed % 3, 4, (72,) * 6, (12,) * 6, (8,) * 6,
        tuple(np.linspace(0.1, 0.9, 9)), (0.1,) * 6, scores, 1.0, 1, "host", "torch",
    )  # fmt: skip
    return {"version": 1, "key": spec.key(), "spec": spec.identity(), **run.to_json()}


def test_report_layout_and_paired_differences(tmp_path: Path) -> None:
    acc = {("er", 0): 0.20, ("eru", 0): 0.25, ("er", 1): 0.30, ("eru", 1): 0.27, ("er", 2): 0.1}
    results = {}
    for (m, s), a in acc.items():
        r = _fake(m, s, "off", a, forg=0.05 if m == "er" else 0.02)
        results[r["key"]] = r
    r = _fake("gbdt", 0, "none", 0.4)
    results[r["key"]] = r
    md = write_terrain_report(results, tmp_path, "arte experiment terrain-ocl --seeds 3")
    text = md.read_text()
    assert "| Method | from Off |" in text and "| ER | 20.00 (10.00) n=3 |" in text
    # seeds 0 and 1 paired: +5 and -3 points; seed 2 has no ERU run
    assert "| from Off | +1.00 n=2 |" in text
    assert "ERU − ER over all 2 pairs: +1.00 points (standard error 4.00)" in text
    assert "ERU − ER over all 2 pairs: -3.00 points (standard error 0.00)" in text  # forgetting
    assert "| gbdt | 40.0 | " in text and "| majority |" in text
    assert "arte experiment terrain-ocl --seeds 3" in text
    payload = json.loads((tmp_path / "terrain_ocl.json").read_text())
    paired = payload["summary"]["paired"]["off"]["final_accuracy"]["er"]
    assert paired["diffs"] == pytest.approx([5.0, -3.0]) and paired["se"] == pytest.approx(4.0)
    assert len(payload["runs"]) == 6 and (tmp_path / "terrain_ocl.png").stat().st_size > 1000
    assert summarize(results)["methods"]["off"]["er"]["final_accuracy"]["n"] == 3


def test_report_prints_the_settings_the_runs_used(tmp_path: Path) -> None:
    at = {"lr": 0.03, "memory": 200}
    runs = [_fake("er", 0, "off", 0.2, **at), _fake("eru", 0, "off", 0.3, eru_lambda=0.01,
                                                   eru_tau=8.0, **at)]  # fmt: skip
    text = write_terrain_report({r["key"]: r for r in runs}, tmp_path).read_text()
    assert "SGD lr 0.03, memory 200, ERU λ 0.01, τ 8." in text
    assert "1e-4" not in text and "0.0001" not in text
    # runs of two λ: both are named; no ERU run: none is
    runs.append(_fake("eru", 1, "off", 0.3, eru_lambda=0.1, eru_tau=8.0, **at))
    assert "ERU λ 0.01 / 0.1, τ 8." in render_report({r["key"]: r for r in runs})
    assert "no ERU run" in render_report({runs[0]["key"]: runs[0]})


def test_study_resumes_through_the_store(cache: Path, tmp_path: Path, monkeypatch) -> None:
    calls: list[str] = []
    real = tocl_run.run_one

    def counting(spec: TerrainSpec) -> dict:
        calls.append(spec.key())
        return real(spec)

    monkeypatch.setattr(tocl_run, "run_one", counting)
    specs = terrain_specs(["er", "eru"], 1, ["random"], references=False, cache=str(cache))
    run_terrain(specs[:1], tmp_path, progress=False)
    assert calls == [specs[0].key()]
    calls.clear()
    res = run_terrain(specs, tmp_path, progress=False)
    assert calls == [specs[1].key()] and set(res) == {s.key() for s in specs}
    calls.clear()
    run_terrain(specs, tmp_path, progress=False)
    assert calls == []
    # a stored run of other settings under the same key is recomputed
    path = tocl.store(tmp_path).path(specs[0].key())
    stored = json.loads(path.read_text())
    path.write_text(json.dumps({**stored, "spec": {**stored["spec"], "guard_m": 9}}))
    run_terrain(specs, tmp_path, progress=False)
    assert calls == [specs[0].key()]
    assert "| ERU − ER |" in (tmp_path / "terrain_ocl.md").read_text()


def test_missing_sample_set_fails_before_any_run(tmp_path: Path) -> None:
    specs = terrain_specs(["er"], 1, ["random"], references=False, cache=str(tmp_path / "none"))
    with pytest.raises(InputError, match="arte sim learnability"):
        run_terrain(specs, tmp_path / "out", progress=False)


def test_cli_runs_the_references_and_a_learner(cache: Path, tmp_path: Path) -> None:
    app = typer.Typer()

    @app.callback()
    def _group() -> None:
        """A stand-in for the `experiment` group."""

    register(app)
    out = tmp_path / "out"
    args = ["terrain-ocl", "--seeds", "1", "--methods", "mir", "--inits", "off"]
    args += ["--out", str(out), "--cache", str(cache)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "3/3 runs finished" in res.output
    text = (out / "terrain_ocl.md").read_text()
    assert "| MIR | " in text and "| joint |" in text and "| gbdt |" in text
    assert len(list((out / "runs").glob("*.json"))) == 3


def test_typed_records_give_back_the_stored_json(cache: Path) -> None:
    for spec in (
        TerrainSpec("eru", 0, "off", cache=str(cache)),
        TerrainSpec("gbdt", 0, "none", cache=str(cache)),
    ):
        res = json.loads(json.dumps(run_one(spec)))  # as the store reads it back
        run = TerrainRun.from_json({"version": 1, "key": spec.key(), **res})
        assert run.online == (spec.method == "eru")
        assert json.dumps(run.to_json()) == json.dumps(res)  # the same fields, order, values
    with pytest.raises(InputError, match="TerrainRun: no 'tasks'"):
        TerrainRun.from_json({"task_accuracy": [], "task_within1": [], "task_spearman": [],
                              "final_accuracy": 0, "final_within1": 0, "final_spearman": 0})  # fmt: skip


def test_a_failed_run_is_in_the_report(cache: Path, tmp_path: Path, monkeypatch) -> None:
    real = tocl_run.run_one

    def failing(spec: TerrainSpec) -> dict:
        if spec.method == "eru":
            raise RuntimeError("no luck")
        return real(spec)

    monkeypatch.setattr(tocl_run, "run_one", failing)
    specs = terrain_specs(["er", "eru"], 1, ["random"], references=False, cache=str(cache))
    with pytest.raises(SweepError):
        run_terrain(specs, tmp_path, progress=False, report=lambda msg: None)
    md = (tmp_path / "terrain_ocl.md").read_text()
    assert f"- {specs[1].key()}: failed: RuntimeError: no luck" in md
    doc = json.loads((tmp_path / "terrain_ocl.json").read_text())
    assert list(doc["failed"]) == [specs[1].key()] and doc["finished_runs"] == 1
