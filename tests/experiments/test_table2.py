"""Table II: the spec, the report on synthetic results, and two short runs through Ray."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arte.core.errors import ConfigError, InputError
from arte.experiments.data.scoring import PlaceScore
from arte.experiments.table2 import (
    RESULT_VERSION,
    StoredRun,
    Table2Run,
    Table2Spec,
    Table2Study,
    is_oracle,
    label,
    store,
    study_specs,
    write_table2,
)
from arte.experiments.table2.records import (
    CostmapRecord,
    CostmapScore,
    ModelAccuracy,
    PmiInterval,
    Route,
    Timing,
)
from arte.metrics.pmi import COMPONENTS
from arte.metrics.stats import Interval
from arte.pipeline.config import ArteConfig
from arte.runners.samples import CYCLES_PER_SAMPLE
from arte.sweep import run_study
from tests.conftest import require_or_skip

PLACES = 10


def _record(spec: Table2Spec, z_top5: float, success: bool = True) -> dict[str, Any]:
    """A stored run record as `run_table2` and the store write it, with chosen numbers."""
    rng = np.random.default_rng(spec.trial * 31 + len(spec.method))
    pmi = {
        m: {c: z_top5 * f for c in COMPONENTS}
        for m, f in (("max", 2.0), ("top1", 1.5), ("top5", 1.0))
    }
    truth = np.linspace(0, 1, PLACES)
    pred = np.clip(truth + rng.normal(0, 0.2, PLACES), 0, 1)
    score = PlaceScore(
        spec.method, spec.env, PLACES, 0, 0, 0, Interval(0.5, 0.1, 0.8), Interval(0.2, 0.1, 0.3)
    )
    side = CostmapScore(score, tuple(pred.tolist()), (False,) * PLACES)
    acc = ModelAccuracy(0.3, 0.2, 0.4, 500)
    run = Table2Run(
        env=spec.env,
        method=spec.method,
        trial=spec.trial,
        holdout_seed=spec.holdout_seed,
        success=success,
        reason="goal" if success else "timeout",
        message="reached the goal" if success else "out of time before the goal",
        time_s=60.0 + spec.trial,
        path_length_m=40.0,
        goal_distance_m=0.5,
        route=Route("road", 0.0),
        band_costs={"final": {}, "planner": {}},
        pmi=pmi,
        pmi_interval=PmiInterval((z_top5, z_top5 - 1.0, z_top5 + 1.0)),
        learning_steps_before_drive=50,
        learning_steps=60,
        samples_learned_driving=100,
        replans=80,
        no_path_cycles=0,
        costmap=CostmapRecord(
            tuple(truth.tolist()), tuple(truth.tolist()), ("road",) * PLACES, 0, side, side
        ),
        accuracy={"after_run": {"online_heldout": acc, "offline_heldout": acc}},
        maps=None,
        wall_s={"total": 100.0},
        timings_ms={"cycle": Timing(10.0, 20.0, 400)},
        host="test",
        torch="test",
    )
    return StoredRun(RESULT_VERSION, spec.key(), spec, run).to_json()


def test_a_stored_record_reads_back_to_the_same_json_and_a_bad_one_is_named() -> None:
    spec = Table2Spec("env1", "eru", 2, places=PLACES)
    rec = _record(spec, 3.0)
    assert StoredRun.from_json(json.loads(json.dumps(rec))).to_json() == rec
    assert list(rec)[:3] == ["version", "key", "spec"] and rec["spec"] == spec.identity()
    # a record written before routes, band costs and the PMI interval were recorded reads,
    # and writes none of them
    old = {k: v for k, v in rec.items() if k not in ("route", "band_costs", "pmi_interval")}
    back = StoredRun.from_json(old)
    assert back.to_json() == old and back.run.route is None and back.run.pmi_interval is None
    # NaN and infinities in the codec's form come back as numbers
    rec["costmap"]["truth_raw"][0] = "inf"
    rec["pmi"]["top5"]["z"] = None
    back = StoredRun.from_json(rec)
    assert back.run.costmap.truth_raw[0] == math.inf and math.isnan(back.run.pmi["top5"]["z"])
    with pytest.raises(InputError, match=re.escape("env1-eru-t2-p10.costmap.final: no 'pred'")):
        del rec["costmap"]["final"]["pred"]
        StoredRun.from_json(rec)
    with pytest.raises(InputError, match=re.escape("learning_steps: '5' is not an integer")):
        StoredRun.from_json({**old, "learning_steps": "5"})


def test_the_spec_names_its_settings_and_refuses_bad_ones() -> None:
    s = Table2Spec("env2", "eru", 3)
    assert s.key() == "env2-eru-t3" and s.holdout_seed == 4
    assert "cache_dir" not in s.identity() and "out_dir" not in s.identity()
    quick = Table2Spec("env2", "mean", 0, online_samples=40, max_time_s=4.0, places=10)
    assert quick.key() == "env2-mean-t0-on40-T4-p10"
    specs = study_specs(2, ["env1", "env2"], ["off", "eru"])
    assert [s.key() for s in specs[:4]] == [
        "env1-off-t0",
        "env1-eru-t0",
        "env2-off-t0",
        "env2-eru-t0",
    ]
    for bad in ({"method": "sgd"}, {"places": 15}, {"online_samples": 501}, {"trial": -1}):
        with pytest.raises(ConfigError):
            Table2Spec(**{"env": "env2", "method": "eru", "trial": 0, **bad})  # type: ignore[arg-type]


def test_the_report_lays_out_table_ii_counts_a_failed_run_and_pairs_by_trial(
    tmp_path: Path,
) -> None:
    specs = study_specs(3, ["env1", "env2"], ["mean", "off", "eru"], places=PLACES)
    # ARTE's top-5 % z is 1.0 below Off's in every trial: the paired difference is exactly -1
    z = {"mean": 3.0, "off": 4.0, "eru": 3.0}
    failed = "env2-off-t2-p10"
    results = {
        s.key(): _record(s, z[s.method] + 0.5 * s.trial, success=s.trial != 1 or s.method != "mean")
        for s in specs
        if s.key() != failed
    }
    paths = write_table2(
        results, tmp_path, specs, failures={failed: "Traceback\nInputError: boom"}, command="arte x"
    )
    md = paths["md"].read_text()
    assert "Runs finished: 17 of 18; failed: 1; not run yet: 0" in md
    assert f"- {failed}: failed: InputError: boom" in md
    # the paper's rows and columns, per env
    assert "## env1" in md and "## env2" in md
    assert "| Metric | Mean | Off | ARTE |" in md
    for row in ("PMI-Max z", "PMI-abs-Top1% roll", "PMI-abs-Top5% yaw"):
        assert f"| {row} |" in md
    # mean (std) over the three trials: 3.0, 3.5, 4.0 -> 3.500 (0.500); bold is the row's best
    env1 = md.split("## env1")[1].split("## env2")[0]
    top5z = next(line for line in env1.splitlines() if line.startswith("| PMI-abs-Top5% z |"))
    assert top5z == "| PMI-abs-Top5% z | **3.500 (0.500)** | 4.500 (0.500) | **3.500 (0.500)** |"
    # env2's Off lost a trial: its cell says n=2
    env2 = md.split("## env2")[1].split("## Navigation")[0]
    assert "4.250 (0.354) n=2" in env2
    # navigation: success counted, time over successful runs only
    assert "| success (runs that reached the goal) | 2/3 | **3/3** | **3/3** |" in md
    assert "| time s (successful runs) | **61.0 (1.4) n=2** |" in md  # trial 1 timed out
    assert "| endings | goal 2, timeout 1 | goal 3 | goal 3 |" in md
    # paired by trial: ARTE - Off = -1 exactly in every trial; env2 has two pairs only
    assert "| PMI-abs-Top5% z (lower better) | +0.000 ± 0.000 (n=3) | -1.000 ± 0.000 (n=3) |" in md
    env2_paired = md.split("### ARTE − each baseline, env2")[1].split("###")[0]
    assert "-1.000 ± 0.000 (n=2)" in env2_paired
    assert "ARTE − Off over all 5 pairs: -1.000 PMI-abs-Top5% z" in md
    assert "```sh\narte x\n```" in md
    doc = json.loads(paths["json"].read_text())
    assert doc["finished_runs"] == 17 and list(doc["failed"]) == [failed]
    cell = doc["table2"]["env1"]["PMI-abs-Top5% z"]["ARTE"]
    assert cell["n"] == 3 and math.isclose(cell["mean"], 3.5) and math.isclose(cell["std"], 0.5)
    assert doc["paired_differences"]["env1"]["PMI-abs-Top5% z"]["off"] == [-1.0, -1.0, -1.0]
    # a run not yet run (no failure given) is counted as such
    md2 = write_table2(
        {k: v for k, v in results.items() if "env1-eru-t0" not in k}, tmp_path, specs
    )
    assert "not run yet: 2" in md2["md"].read_text()


@pytest.mark.ray
@pytest.mark.sim
@pytest.mark.timeout(900)  # collects four short tours on a fresh machine
def test_two_short_runs_through_a_local_two_cpu_ray_cluster(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    try:
        import ray
    except ImportError:
        require_or_skip("ray is not installed (pip install -e '.[ocl]')")
    # short tours (20 samples) of env2, seeds 0 (the trial) and 1 (held out): collected into
    # the test's own cache on a fresh machine (seconds), linked from the shared one if there
    shared = Path(__file__).resolve().parents[2] / "runs" / "cache"
    cache = tmp_path / "cache"
    cache.mkdir()
    for f in shared.glob("env2-o*line-s[01]-n20-*.npz"):
        (cache / f.name).symlink_to(f)
    specs = study_specs(
        [0], ["env2"], ["mean", "eru"], offline_samples=20, online_samples=20, set_size=20,
        max_time_s=3.0, places=PLACES, n_boot=50, cache_dir=str(cache),
    )  # fmt: skip
    out = tmp_path / "out"
    results = run_study(Table2Study(out, tuple(specs), "test"), specs, workers=2, progress=False)
    assert not ray.is_initialized()
    assert sorted(results) == sorted(s.key() for s in specs)
    for s in specs:
        rec = store(out).load(s)
        assert rec is not None and rec["reason"] == "timeout" and rec["pmi"]["top5"]["z"] > 0
        assert len(rec["costmap"]["final"]["pred"]) == PLACES
        assert (out / rec["maps"]).is_file()
    eru = results["env2-eru-t0-off20-on20-n20-T3-p10-b50"]
    # 20 samples: two batches of 10, the first's memory steps (ArteConfig.replay_steps) in
    # the cycles before the second, the second's in the 6 cycles its last sample gets
    replay = ArteConfig().replay_steps
    assert eru["learning_steps_before_drive"] == 2 + replay + CYCLES_PER_SAMPLE - 1
    assert any(cache.glob("truth-env2-online-s0-n10-*.npz"))
    md = (out / "table2.md").read_text()
    assert "Runs finished: 2 of 2" in md and "| Metric | Mean | ARTE |" in md


def _table2_cli(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, *args: str
) -> tuple[Any, list[Table2Spec]]:
    """`arte experiment table2 <args>` in-process, the study itself replaced: the result and
    the specs it would have run."""
    from typer.testing import CliRunner

    import arte.experiments.table2 as table2_pkg
    import arte.sweep
    from arte.cli.main import app

    ran: list[Table2Spec] = []

    def fake_run(_study: object, specs: list[Table2Spec], *_a: object, **_k: object) -> dict:
        ran.extend(specs)
        return {}

    monkeypatch.setattr(table2_pkg, "prepare_cache", lambda *_a, **_k: None)
    monkeypatch.setattr(arte.sweep, "run_study", fake_run)
    base = ["experiment", "table2", "--out", str(tmp_path / "o"), "--cache", str(tmp_path / "c")]
    return CliRunner().invoke(app, [*base, *args]), ran


def test_the_cli_takes_the_trials_by_seed_or_by_count(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    res, ran = _table2_cli(
        tmp_path, monkeypatch, "--seeds", "10, 11,12", "--envs", "env1",
        "--methods", "oracle,offline-oracle",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert [(s.trial, s.method) for s in ran] == [
        (t, m) for t in (10, 11, 12) for m in ("oracle", "offline-oracle")
    ]
    assert {s.holdout_seed for s in ran} == {11, 12, 13}  # the held-out world stays trial + 1
    res, ran = _table2_cli(
        tmp_path, monkeypatch, "--trials", "3", "--envs", "env1", "--methods", "off"
    )
    assert res.exit_code == 0 and [s.trial for s in ran] == [0, 1, 2]
    res, ran = _table2_cli(tmp_path, monkeypatch, "--envs", "env1", "--methods", "off")
    assert res.exit_code == 0 and [s.trial for s in ran] == [0, 1, 2, 3, 4]  # the default: 5
    res, ran = _table2_cli(
        tmp_path, monkeypatch, "--seeds", "4,5", "--allow-reserved-seeds", "--envs", "env1",
        "--methods", "off",
    )  # fmt: skip
    assert res.exit_code == 0 and [s.trial for s in ran] == [4, 5]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--seeds", "3,5,9"], "includes seed 5, 9: seeds 5–9 are kept for an independent check"),
        (["--trials", "7"], "--trials 7 includes seed 5, 6: seeds 5–9 are kept"),
        (["--trials", "2", "--seeds", "0,1"], "--trials and --seeds exclude each other"),
        (["--seeds", "1,x"], "--seeds: 'x' is not a seed"),
        (["--seeds", "-1"], "--seeds: '-1' is not a seed"),
        (["--seeds", "2,2"], "seed 2 is given twice"),
        (["--seeds", " , "], "no seed given"),
        (["--methods", "eru,sgd"], "unknown method 'sgd'"),
        (["--envs", ""], "--envs '': needs at least one value"),
    ],
)
def test_the_cli_refuses_bad_trials_and_methods_in_one_line_before_writing_anything(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], match: str
) -> None:
    res, ran = _table2_cli(tmp_path, monkeypatch, *args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], res.stderr
    if "seeds 5–9" in match:  # the rule's line says how to override it
        assert lines[0].endswith("(--allow-reserved-seeds overrides)")
    assert not ran and not res.stdout.strip()
    assert not (tmp_path / "o").exists() and not (tmp_path / "c").exists()


def test_the_report_counts_route_changes_and_arte_s_share_of_the_oracle_s_gain(
    tmp_path: Path,
) -> None:
    specs = study_specs(4, ["env1"], ["mean", "off", "eru", "oracle"], places=PLACES)
    # Off 4, Mean 3.5, ARTE 3, Oracle 2 in every trial: ARTE gets 1 of the Oracle's 2 over Off
    z = {"mean": 3.5, "off": 4.0, "eru": 3.0, "oracle": 2.0}
    results = {}
    for s in specs:
        rec = _record(s, z[s.method] + 0.1 * s.trial)
        band = "north" if s.method == "oracle" or (s.method == "eru" and s.trial < 3) else "direct"
        rec["route"] = {"band": band, "median_y_m": 10.0 if band == "north" else 0.0}
        road = {"mean": 0.5, "off": 0.5, "eru": 0.7, "oracle": 0.9}[s.method]
        rec["band_costs"] = {"planner": {"direct": road, "north": 0.4, "south": None}}
        results[s.key()] = rec
    paths = write_table2(results, tmp_path, specs)
    md = paths["md"].read_text()
    assert "| Metric | Mean | Off | ARTE | Oracle |" in md
    assert "| env1 | road 4 | road 4 | north 3, road 1 | north 4 |" in md
    assert "ARTE's route differs from Off's in 3 of 4 trials" in md
    # road minus detour cost of each method's planner map (the south band unseen); these
    # records hold no strips beside the road (written before them): that row says so
    assert (
        "| env1 | road − detour | +0.100 (+0.000) | +0.100 (+0.000) | +0.300 (+0.000) | "
        "+0.500 (+0.000) |" in md
    )
    assert "| env1 | road − beside the road | — | — | — | — |" in md
    assert "Oracle gain over Off +2.000, ARTE's +1.000: share 0.50 (n=4)" in md
    assert "Oracle gain over Mean +1.500, ARTE's +0.500: share 0.33 (n=4)" in md
    doc = json.loads(paths["json"].read_text())
    assert doc["routes"]["env1"]["arte_off_routes_differ"] == [3, 4]
    assert math.isclose(doc["routes"]["env1"]["oracle_gain_over_off"]["share"], 0.5)
    # the Oracle is a method of the study, not of the loop
    assert Table2Spec("env1", "oracle", 0).key() == "env1-oracle-t0"


def test_the_report_sets_the_two_oracles_side_by_side_by_trial(tmp_path: Path) -> None:
    specs = study_specs(3, ["env1", "env2"], ["off", "eru", "oracle", "offline-oracle"],
                        places=PLACES)  # fmt: skip
    # Offline Oracle − Oracle: +1.0, +1.5, +0.5 (mean +1.0, standard error 0.5 / sqrt(3))
    z = {"off": 4.0, "eru": 3.5, "oracle": 2.0, "offline-oracle": 3.0}
    routes = {"oracle": [5.0, 5.0, 5.0], "offline-oracle": [0.2, -0.4, 4.5]}
    missing = "env2-offline-oracle-t1-p10"  # env2: one trial has no Offline Oracle yet
    results = {}
    for s in specs:
        if s.key() == missing:
            continue
        extra = {0: 0.0, 1: 0.5, 2: -0.5}[s.trial] if s.method == "offline-oracle" else 0.0
        rec = _record(s, z[s.method] + extra)
        if s.method in routes:
            y = routes[s.method][s.trial]
            rec["route"] = {"band": "old name", "median_y_m": y}  # the band follows the median
            rec["accuracy"] = {"before_drive": {}, "after_run": {}}  # no model to score
        planner = {"north": 0.3, "direct": 0.8, "south": 0.5}
        if s.env == "env1":  # env1's records hold the strips beside the road, env2's do not
            planner |= {"north of the road": 0.2, "south of the road": 0.4}
        rec["band_costs"] = {"final": planner, "planner": planner}
        results[s.key()] = rec
    paths = write_table2(results, tmp_path, specs)
    md = paths["md"].read_text()
    assert "| Metric | Off | ARTE | Oracle | Offline Oracle |" in md
    # neither Oracle has a model: no accuracy; both are baselines of the paired differences
    acc = next(ln for ln in md.splitlines() if ln.startswith("| adaptation: online held-out acc"))
    assert acc.endswith("| — | — |")
    assert "| ARTE − Off | ARTE − Oracle | ARTE − Offline Oracle |" in md
    # road − detour: 0.8 − 0.4; road − beside the road: 0.8 − 0.3 in env1, unknown in env2
    assert "| env1 | road − detour | +0.400 (+0.000) |" in md
    assert "| env1 | road − beside the road | +0.500 (+0.000) |" in md
    assert "| env2 | road − beside the road | — | — | — | — |" in md
    assert "| env1 | road 3 | road 3 | north of the road 3 | north of the road 1, road 2 |" in md
    # per env: what adapting can win, and in how many trials the Oracles' routes differ
    assert (
        "Offline Oracle − Oracle +1.000 ± 0.289 PMI-abs-Top5% z (n=3), what adapting can win; "
        "the Oracles' routes differ in 2 of 3 trials." in md
    )
    assert "Offline Oracle − Oracle +0.750 ± 0.250 PMI-abs-Top5% z (n=2)" in md
    assert "the Oracles' routes differ in 1 of 2 trials." in md
    # the table, a row per env and trial
    assert "| env1 | 0 | north of the road (+5.0 m) | road (+0.2 m) | yes | +1.000 |" in md
    assert (
        "| env1 | 2 | north of the road (+5.0 m) | north of the road (+4.5 m) | no | +0.500 |" in md
    )
    assert "| env2 | 1 | north of the road (+5.0 m) | — | — | — |" in md
    doc = json.loads(paths["json"].read_text())
    pair = doc["routes"]["env1"]["oracles"]
    assert pair["routes_differ"] == [2, 3] and pair["trials"]["0"]["routes_differ"] is True
    gap = pair["offline_minus_oracle_top5_z"]
    assert math.isclose(gap["mean"], 1.0) and math.isclose(gap["se"], 0.5 / math.sqrt(3))
    assert doc["routes"]["env2"]["road_minus_beside_road"]["Oracle"] == []
    # the oracle methods of the study: not of the loop; their keys and labels
    s = Table2Spec("env1", "offline-oracle", 0)
    assert s.key() == "env1-offline-oracle-t0" and label("offline-oracle") == "Offline Oracle"
    assert is_oracle("offline-oracle") and is_oracle("oracle") and not is_oracle("mean")


def test_the_stored_records_of_the_studies_read_back_byte_for_byte() -> None:
    root = Path(__file__).resolve().parents[2] / "results"
    files = sorted([*root.glob("table2*/runs/*.json"), *root.glob("archive/table2*/runs/*.json")])
    if not files:
        pytest.skip("results/table2* are not in this checkout")
    for f in files[::8]:  # each env and method of each study (all 240 were checked once)
        text = f.read_text(encoding="utf-8")
        if json.loads(text)["version"] != RESULT_VERSION:
            continue  # the store reads only its version's (results/table2_check: version 1)
        assert json.dumps(StoredRun.from_json(json.loads(text)).to_json(), indent=1) == text, f
