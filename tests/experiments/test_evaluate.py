"""`arte evaluate`: places chosen before any model, the replayed stream equal to the live loop,
and a small end-to-end run."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco")

from arte.experiments.evaluate import EvalConfig, evaluate
from arte.pipeline import Arte, ArteConfig
from arte.pipeline.offline import train_offline
from arte.runners.tour import drive, robot_geometry
from arte.runners.truth import STRATA, choose_places
from arte.sim import ENVIRONMENTS, Rock
from tests.sim.conftest import flat_world


def test_places_cover_every_stratum_on_and_off_the_routes_and_depend_on_the_seed() -> None:
    routes = dict(ENVIRONMENTS["env2"].routes)
    pts, strata = choose_places(routes, 60, seed=3)
    assert pts.shape == (60, 2) and len(strata) == 60
    assert {s: strata.count(s) for s in STRATA} == dict.fromkeys(STRATA, 12)
    band_y = {"north": 10.0, "centre": 0.0, "south": -10.0}
    for s, y0 in band_y.items():
        dy = np.abs(pts[[k for k, t in enumerate(strata) if t == s], 1] - y0)
        assert (dy <= 0.6).sum() == 6 and (dy >= 1.5).sum() == 6  # on and off the route
    again, _ = choose_places(routes, 60, seed=3)
    other, _ = choose_places(routes, 60, seed=4)
    assert np.array_equal(pts, again) and not np.array_equal(pts, other)
    assert np.all(np.abs(pts[:, 0]) <= 12) and np.all(np.abs(pts[:, 1]) <= 13)


def test_replaying_the_stream_gives_the_live_loops_weights() -> None:
    bumps = tuple(Rock(float(x), 0.28, 0.3, 0.06) for x in np.arange(-4.0, 6.0, 1.3))
    path = [(-10.0, 0.0), (11.0, 0.0)]
    world = flat_world(rocks=bumps)
    geo = robot_geometry(world)
    cfg = ArteConfig(method="mean", min_online_batch=3, max_online_batch=5)
    cfg = replace(cfg, robot=geo)
    rec = Arte(cfg)
    cycles: list[list[object]] = []
    drive(world, rec, path, learn=False, on_cycle=lambda new: cycles.append(new))
    samples = rec.recent_samples()
    assert len(samples) > 40
    off = train_offline(samples, replace(cfg, offline=replace(cfg.offline, epochs=3)))
    eru = replace(cfg, method="eru")
    live = Arte(eru, off)
    drive(world.fork(), live, path)  # same seed: the same stream
    replay = Arte(eru, off)
    for new in cycles:
        if new:
            replay.add_samples(new)  # type: ignore[arg-type]
        replay.process()
    assert live.samples_seen == len(samples)  # the same stream
    assert len(live.steps) == len(replay.steps) > 5
    for (k, a), (_, b) in zip(
        live.model.state_dict().items(),  # type: ignore[union-attr]
        replay.model.state_dict().items(),  # type: ignore[union-attr]
        strict=True,
    ):
        assert torch.equal(a, b), k


def test_a_small_evaluation_writes_its_report(tmp_path: Path) -> None:
    cfg = EvalConfig(
        envs=("env2",),
        seeds=(0,),
        methods=("mean", "off", "eru"),
        offline_samples=30,
        online_samples=20,
        places_per_env=10,
        n_boot=200,
        cache_dir=str(tmp_path / "cache"),
    )
    stages: set[str] = set()
    res = evaluate(cfg, tmp_path / "out", progress=lambda s, d, n: stages.add(s))
    assert {"cases", "env2 s0: probing", "env2 s0: online drive"} <= stages
    for name in ("scores.md", "scores.json", "scores.png", "cases.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    scores = {(s["method"], s["group"]): s for s in res["scores"]}
    assert set(scores) == {(m, g) for m in ("mean", "off", "eru") for g in ("env2", "pooled")}
    # every place is scored or counted unknown: none dropped
    for s in scores.values():
        assert s["n"] + s["n_unknown"] == 10
    cases = json.loads((tmp_path / "out" / "cases.json").read_text())["cases"]
    assert cases[0]["samples_online"] >= 20 and len(cases[0]["truth_raw"]) == 10
    # a rerun resumes from the kept case: no probing, the same scores
    stages.clear()
    again = evaluate(cfg, tmp_path / "out", progress=lambda s, d, n: stages.add(s))
    assert stages == {"cases"}
    assert again["scores"] == res["scores"]


def test_bad_configs_say_what_is_wrong() -> None:
    from arte.core.errors import InputError

    with pytest.raises(InputError, match="unknown methods"):
        EvalConfig(methods=("eru", "magic"))
    with pytest.raises(InputError, match="multiple of 10"):
        EvalConfig(places_per_env=15)
    with pytest.raises(InputError, match="unknown environment"):
        EvalConfig(envs=("env9",))


@pytest.mark.timeout(900)
def test_a_rerun_with_more_methods_or_a_damaged_case_file_resumes(tmp_path: Path) -> None:
    """Issue 31: more --methods compute only the missing methods (the probe's truth and the
    other methods' predictions reused); a truncated or Latin-1 case file is reported by name
    and its case recomputed."""
    cfg = EvalConfig(
        envs=("env2",), seeds=(0,), methods=("mean", "off"), offline_samples=30,
        online_samples=20, places_per_env=10, n_boot=200, cache_dir=str(tmp_path / "cache"),
    )  # fmt: skip
    out = tmp_path / "out"
    evaluate(cfg, out)
    (case,) = (out / "runs").glob("*.json")  # the case's record in the study's store
    first = json.loads(case.read_text())
    more = replace(cfg, methods=("mean", "off", "eru"))
    stages: set[str] = set()
    messages: list[str] = []
    res = evaluate(more, out, progress=lambda s, d, n: stages.add(s), report=messages.append)
    assert "env2 s0: eru" in stages and "env2 s0: probing" not in stages
    assert "env2 s0: mean" not in stages and "env2 s0: off" not in stages
    assert messages == [f"completing {case.stem}: {case}: no predictions of eru (computed now; "
                        "the truth and the other methods' predictions are kept)"]  # fmt: skip
    kept = json.loads(case.read_text())
    assert kept["truth_raw"] == first["truth_raw"] and kept["places"] == first["places"]
    assert kept["pred"]["mean"] == first["pred"]["mean"] and len(kept["pred"]["eru"]) == 10
    assert {s["method"] for s in res["scores"]} == {"mean", "off", "eru"}
    whole = case.read_text()
    for damaged in (whole[: len(whole) // 2].encode(), "é".encode("latin-1") + whole.encode()):
        case.write_bytes(damaged)
        stages.clear()
        messages.clear()
        evaluate(more, out, progress=lambda s, d, n: stages.add(s), report=messages.append)
        assert any(str(case) in m and "recomputing" in m for m in messages), messages
        assert "env2 s0: probing" in stages  # the case made anew
        again = json.loads(case.read_text())
        assert set(again["pred"]) == {"mean", "off", "eru"}
        assert again["truth_raw"] == first["truth_raw"]  # the same seed: the same truth


def test_the_report_before_any_case_names_the_cases_without_a_result(tmp_path: Path) -> None:
    """Issue 32: the report is written before the first case and after a failure; the cases
    without a result are listed (scores.md) and counted (cases.json)."""
    from arte.experiments.evaluate import study_specs, write_evaluation
    from arte.sweep import Standing

    cfg = EvalConfig(envs=("env2",), seeds=(0, 1), places_per_env=10)
    keys = tuple(s.key() for s in study_specs(cfg))
    assert keys == ("env2-s0-off500-on500-p10", "env2-s1-off500-on500-p10")
    standing = Standing(keys, {}, {keys[1]: "Traceback ...\nRuntimeError: the probe fell over"})
    out = write_evaluation([], cfg, tmp_path, "arte evaluate --seeds 0,1", standing)
    assert out["scores"] == [] and set(out["paths"]) == {"md", "json"}
    md = (tmp_path / "scores.md").read_text()
    assert "No case has finished yet." in md and "`arte evaluate --seeds 0,1`" in md
    assert f"- {keys[0]}: not run yet" in md
    assert f"- {keys[1]}: failed: RuntimeError: the probe fell over" in md
    doc = json.loads((tmp_path / "cases.json").read_text())
    assert doc["cases"] == [] and doc["finished_runs"] == 0 and doc["not_run"] == [keys[0]]
    assert list(doc["failed"]) == [keys[1]]
