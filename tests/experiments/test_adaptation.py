"""`arte experiment adaptation` on synthetic sample sets whose felt cost follows another C_n
channel after the change: an online learner re-ranks, the reference learns it, Off does not."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from arte.core.errors import ConfigError
from arte.experiments.adaptation import (
    AdaptationStudy,
    AdaptRow,
    AdaptRun,
    AdaptSpec,
    EruSetting,
    run_one,
)
from arte.pipeline.config import ArteConfig
from arte.runners.samples import cache_path
from arte.sweep import run_study as run_on_engine

N = 160


def run_adaptation(specs: list[AdaptSpec], out: Path, **kw: Any) -> dict[str, Any]:
    """The study into `out` on the engine, as the command runs it."""
    return run_on_engine(AdaptationStudy(Path(out)), specs, **kw)


def _write_set(cache, env: str, cond: str, seed: int) -> None:
    rng = np.random.default_rng(1000 * seed + (cond == "online"))
    patches = np.zeros((N, 3, 10, 10), np.float32)
    level = rng.uniform(0, 1, (N, 3)).astype(np.float32)
    patches += level[:, :, None, None] * rng.uniform(0.7, 1.0, (N, 3, 10, 10)).astype(np.float32)
    # offline the wheels feel the height channel, online the roughness channel
    feel = level[:, 0] if cond == "offline" else level[:, 2]
    costs = feel + rng.normal(0, 0.05, N)
    xy = np.cumsum(np.full((N, 2), 0.25), axis=0) - 20.0
    # one far view a sample: the same place, a sparser look (half its cells unseen)
    mask = rng.uniform(0, 1, (N, 1, 1, 10, 10)) < 0.5
    views = (patches[:, None] * mask).astype(np.float32)
    np.savez_compressed(
        cache_path(cache, env, cond, seed, N), patches=patches, costs=costs, xy=xy,
        view_patches=views, view_known=np.full((N, 1), 0.5, np.float32),
        view_range=np.full((N, 1), 5.0, np.float32),
    )  # fmt: skip


@pytest.fixture
def cache(tmp_path):
    for seed in (0, 1):
        for cond in ("offline", "online"):
            _write_set(tmp_path, "env1", cond, seed)
    return tmp_path


def test_an_online_learner_re_ranks_and_the_reference_learns_the_change(cache) -> None:
    common = {"counts": (0, 50, 150), "samples": N, "cache": str(cache)}
    eru = AdaptRun.from_json(run_one(AdaptSpec("env1", 0, "eru", **common)))
    ref = AdaptRun.from_json(run_one(AdaptSpec("env1", 0, "reference", **common)))
    rows = {r.n: r for r in eru.rows}
    # the Off model ranks the old world's places, not the new one's
    assert rows[0].offline > 0.6 and abs(rows[0].online) < 0.3
    assert rows[150].online > rows[0].online + 0.3
    refs = {r.n: r for r in ref.rows}
    assert np.isnan(refs[0].online) and refs[150].online > 0.7
    assert refs[0].bands is None and refs[0].views is None  # the reference scores no bands
    # the views (sparser looks at the same places) are scored too, and so are the bands
    assert rows[150].views is not None and rows[0].views is not None
    assert rows[150].views > rows[0].views + 0.2
    assert set(rows[150].bands or {}) == {"south", "beside_south", "road", "beside_north", "north"}


def test_the_report_shows_the_contrasts_and_the_targets(cache, tmp_path) -> None:
    common = {"counts": (0, 100, 150), "samples": N, "cache": str(cache)}
    specs = [AdaptSpec("env1", 0, m, **common) for m in ("eru", "reference")]
    run_adaptation(specs, tmp_path / "o", progress=False)
    md = (tmp_path / "o" / "adaptation.md").read_text()
    assert "far views" in md and "road − north" in md
    assert "## Targets (issue 29)" in md and "| env1 |" in md.split("## Targets")[1]
    assert (
        AdaptSpec("env1", 0, "eru", replay_steps=3, optimizer="sgd").key().endswith("-sgd-rs3-n500")
    )
    with pytest.raises(ConfigError, match="optimizer"):
        AdaptSpec("env1", 0, "eru", optimizer="lbfgs")


def test_the_study_writes_its_report_and_resumes(cache, tmp_path) -> None:
    out = tmp_path / "out"
    specs = [
        AdaptSpec("env1", 0, m, counts=(0, 50), samples=N, cache=str(cache))
        for m in ("ft", "reference")
    ]
    first = run_adaptation(specs, out, progress=False)
    assert set(first) == {s.key() for s in specs}
    md = (out / "adaptation.md").read_text()
    assert "## env1: online tour (adaptation)" in md and "| FT |" in md
    assert (out / "adaptation.png").stat().st_size > 1000
    summary = json.loads((out / "adaptation.json").read_text())["summary"]
    assert summary["env1"]["ft"]["n"] == [0, 50]
    stamp = (out / "runs" / f"{specs[0].key()}.json").stat().st_mtime_ns
    run_adaptation(specs, out, progress=False)  # resumes: nothing recomputed
    assert (out / "runs" / f"{specs[0].key()}.json").stat().st_mtime_ns == stamp


@pytest.mark.parametrize(
    "bad", [{"method": "sgd"}, {"counts": (50, 0)}, {"counts": (0, 9999)}, {"iterations": 0}]
)
def test_bad_specs_are_refused(bad) -> None:
    kw = {"env": "env1", "seed": 0, "method": "eru", **bad}
    with pytest.raises(ConfigError):
        AdaptSpec(**kw)


def test_cli_refuses_counts_beyond_the_tour_with_exit_2(tmp_path) -> None:
    from arte.cli.main import app

    res = CliRunner().invoke(
        app,
        ["experiment", "adaptation", "--envs", "env1", "--seeds", "0", "--methods", "ft",
         "--counts", "0,5000", "--out", str(tmp_path / "o"), "--cache", str(tmp_path / "c")],
    )  # fmt: skip
    assert res.exit_code == 2
    assert "counts" in res.output


def test_a_grid_over_erus_lambda_and_tau_is_reported_by_setting(cache, tmp_path) -> None:
    from arte.experiments.adaptation import adaptation_specs

    common = {"counts": (0, 100), "samples": N, "cache": str(cache)}
    specs = []
    for lam in (1e-4, 1e-1):
        for s in adaptation_specs(["env1"], [0], ["er", "eru"], eru_lambda=lam, **common):
            if s not in specs:
                specs.append(s)
    assert [s.method for s in specs] == ["er", "eru", "eru"]  # ER once: it ignores λ
    res = run_adaptation(specs, tmp_path / "o", progress=False)
    assert {r["eru"]["lambda"] for r in res.values() if "eru" in r} == {1e-4, 1e-1}
    md = (tmp_path / "o" / "adaptation.md").read_text()
    tau = f"{ArteConfig().ocl.eru_tau:g}"  # the grid's τ: the loop's default
    assert f"ERU λ=0.0001, τ={tau}" in md and f"ERU λ=0.1, τ={tau}" in md
    assert "## ERU's λ and τ" in md and "**" in md.split("## ERU's λ and τ")[1]
    section = md.split("## ERU's λ and τ")[1]
    assert (
        f"| ERU λ=0.1, τ={tau} − ER |" in section and f"| ERU λ=0.0001, τ={tau} − ER |" in section
    )
    # the targets are the loop's default setting's, named as such
    assert f"ERU at the loop's default setting (ERU λ=0.0001, τ={tau})" in section


def _fake(env: str, seed: int, method: str, online: float, lam: float = 1e-4) -> dict:
    eru = EruSetting(lam, 2.0) if method == "eru" else None
    rows = (AdaptRow(500, 500, online, 0.0),)
    return AdaptRun(env, seed, seed + 1, method, eru, rows, 1.0).to_json()


def test_paired_differences_pair_by_env_and_seed_and_skip_the_unpaired() -> None:
    from arte.experiments.adaptation import paired

    res = {
        "a": _fake("env1", 10, "eru", 0.6), "b": _fake("env1", 10, "er", 0.5),
        "c": _fake("env1", 11, "eru", 0.4), "d": _fake("env1", 11, "er", 0.5),
        "e": _fake("env2", 10, "eru", 0.3), "f": _fake("env2", 10, "er", 0.0),
        "g": _fake("env2", 11, "eru", 0.9),  # no ER run beside it: not a pair
    }  # fmt: skip
    d = paired(res, "eru", "er")
    assert d["n"] == 3 and d["wins"] == 2 and d["losses"] == 1
    assert d["mean"] == pytest.approx((0.1 - 0.1 + 0.3) / 3)
    assert d["se"] == pytest.approx(np.std([0.1, -0.1, 0.3], ddof=1) / np.sqrt(3))
    assert paired(res, "eru", "mir")["n"] == 0


# ---- issue 31: every study resumes --------------------------------------------------------------
def test_the_run_key_holds_every_setting_of_the_identity() -> None:
    """Two runs that may differ in result never share a file: every identity field changes the
    key (and the defaults keep the key older stores were written under)."""
    base = AdaptSpec("env1", 0, "eru")
    assert base.key() == "env1-eru-s0-it1-lrd-mbd-n500"  # stores written before issue 31 resume
    other = {
        "env": "env2", "seed": 1, "method": "er", "counts": (0, 100), "iterations": 2,
        "lr": 1e-3, "memory_batch": 7, "label_sigma": 0.0, "optimizer": "sgd",
        "replay_steps": 3, "replay_batch": 5, "eru_lambda": 0.5, "eru_tau": 3.0,
        "views": False, "samples": 600,
    }  # fmt: skip
    assert set(other) == set(base.identity())
    for name, value in other.items():
        changed = dataclasses.replace(base, **{name: value})
        assert changed.identity() != base.identity()
        assert changed.key() != base.key(), name
    # a rate that 6 significant digits do not name exactly still names its own run
    assert (
        AdaptSpec("env1", 0, "eru", lr=1e-3).key()
        != AdaptSpec("env1", 0, "eru", lr=0.0010000001).key()
    )


def test_another_counts_is_a_run_of_its_own_kept_beside_the_older_one(cache, tmp_path) -> None:
    out = tmp_path / "out"
    old = AdaptSpec("env1", 0, "ft", counts=(0, 50), samples=N, cache=str(cache))
    run_adaptation([old], out, progress=False)
    old_file = out / "runs" / f"{old.key()}.json"
    before = old_file.read_bytes()
    new = dataclasses.replace(old, counts=(0, 100))
    messages: list[str] = []
    res = run_adaptation([new], out, progress=False, report=messages.append)
    assert old_file.read_bytes() == before  # the older study's run is kept, untouched
    assert [r["n"] for r in res[new.key()]["rows"]] == [0, 100] and new.key() != old.key()
    assert not any("recomputing" in m for m in messages)
    summary = json.loads((out / "adaptation.json").read_text())["summary"]
    assert summary["env1"]["ft"]["n"] == [0, 100]  # the report is the requested study's


@pytest.mark.parametrize(
    "damage",
    [
        lambda rec: rec.pop("rows"),
        lambda rec: rec.update(rows="garbage"),
        lambda rec: rec.update(rows=[{"n": 0}]),
        lambda rec: rec.update(method=7),
    ],
    ids=["no-rows", "rows-not-a-list", "rows-short", "method-not-a-name"],
)
def test_a_record_with_a_valid_header_and_a_malformed_body_is_recomputed(
    cache, tmp_path, damage
) -> None:
    out = tmp_path / "out"
    spec = AdaptSpec("env1", 0, "reference", counts=(0, 50), samples=N, cache=str(cache))
    run_adaptation([spec], out, progress=False)
    path = out / "runs" / f"{spec.key()}.json"
    rec = json.loads(path.read_text())
    damage(rec)
    path.write_text(json.dumps(rec))
    messages: list[str] = []
    res = run_adaptation([spec], out, progress=False, report=messages.append)
    assert any(f"recomputing {spec.key()}" in m and str(path) in m for m in messages), messages
    assert [r["n"] for r in res[spec.key()]["rows"]] == [0, 50]
    assert [r["n"] for r in json.loads(path.read_text())["rows"]] == [0, 50]
