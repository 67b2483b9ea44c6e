"""The benchmark's own check (issue 30): the planner's rule on band costs, bands from odometry
positions, held-out separability and band order on sets whose answer is known, the targets,
the report and the command's refusals."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from arte.experiments.benchmark import (
    BANDS,
    band_order,
    env_checks,
    gain_summary,
    route_costs,
    route_lengths,
    sample_bands,
    separability,
)
from arte.experiments.benchmark_report import write_benchmark
from arte.runners.samples import SampleSet

pytest.importorskip("sklearn")


def _set(seed: int, contrast: float, costs_by_band: dict[str, float], n: int = 30) -> SampleSet:
    """Samples in the three bands (odometry positions: the start is (-18, 0), heading east):
    each band's patches carry `contrast` x its band index in the roughness channel, plus noise;
    costs are the band's value plus noise."""
    rng = np.random.default_rng(seed)
    xy, patches, costs = [], [], []
    for k, b in enumerate(BANDS):
        y = {"direct": 0.0, "north": 10.0, "south": -10.0}[b]
        for _ in range(n):
            xy.append((rng.uniform(-10, 10) + 18.0, y + rng.uniform(-1.5, 1.5)))
            p = rng.normal(0, 0.05, (3, 8, 8)).astype(np.float32)
            p[2] += contrast * k
            patches.append(p)
            costs.append(costs_by_band[b] + rng.normal(0, 0.2))
    return SampleSet("env1", "online", seed, np.array(patches), np.array(costs), np.array(xy))


COSTS = {"direct": 4.0, "north": 2.0, "south": 3.0}


def test_route_costs_follow_the_planners_rule() -> None:
    lengths = route_lengths("env1")
    assert lengths["direct"] == pytest.approx(36.0)
    assert lengths["north"] == pytest.approx(48.4, abs=0.05)
    # the road at the top level detours to a band at 0.3; a road at 0.12 beside bands at 0.1 stays
    c = route_costs({"direct": 1.0, "north": 0.3, "south": 0.5}, lengths, 10.0)
    assert min(c, key=c.__getitem__) == "north"
    c = route_costs({"direct": 0.12, "north": 0.1, "south": 0.1}, lengths, 10.0)
    assert min(c, key=c.__getitem__) == "direct"  # 1.34 x the band plus 12.4 m / w decides


def test_sample_bands_come_from_the_odometry_position() -> None:
    s = SampleSet("env1", "online", 0, np.zeros((4, 3, 8, 8), np.float32), np.ones(4),
                  np.array([[18.0, 0.0], [18.0, 10.5], [18.0, -9.0], [18.0, 5.0]]))  # fmt: skip
    assert list(sample_bands(s, "env1")) == ["direct", "north", "south", ""]


def test_separability_tells_distinct_bands_apart_and_not_identical_ones() -> None:
    distinct = {sd: _set(sd, 0.5, COSTS) for sd in range(3)}
    same = {sd: _set(sd, 0.0, COSTS) for sd in range(3)}
    a = separability(distinct, "env1")
    b = separability(same, "env1")
    assert a["north"]["auc"] > 0.95 and a["south"]["auc"] > 0.95 and a["north"]["n"] == 180
    assert 0.3 < b["north"]["auc"] < 0.7 and 0.3 < b["south"]["auc"] < 0.7


def test_band_order_is_learned_where_the_look_carries_the_cost() -> None:
    sets = {sd: _set(sd, 0.5, COSTS) for sd in range(3)}
    order = sorted(BANDS, key=COSTS.__getitem__)
    rows = band_order(sets, "env1", order)
    assert len(rows) == 3 and all(r["hit"] for r in rows)
    assert [r["test"] for r in rows] == [1, 2, 0]
    blind = band_order({sd: _set(sd, 0.0, COSTS) for sd in range(3)}, "env1", order)
    assert sum(r["hit"] for r in blind) < 3  # a look that says nothing ranks by chance


def test_gain_and_checks() -> None:
    per_seed = {
        s: {"offline-oracle": {"z": 60.0 + s, "route": "direct"},
            "oracle": {"z": 40.0, "route": "north" if s else "direct"}}
        for s in range(5)
    }  # fmt: skip
    g = gain_summary(per_seed)
    assert g["mean"] == pytest.approx(22.0) and g["n"] == 5 and g["routes_differ"] == 4
    env = {
        "gain": g,
        "routes": [{"reranked": True}] * 5,
        "separability": {
            c: {"north": {"auc": 0.95}, "south": {"auc": 0.85}} for c in ("offline", "online")
        },
        "order": {c: [{"hit": True}] * 4 + [{"hit": False}] for c in ("offline", "online")},
        "spearman": {c: {0: 0.6, 1: 0.5} for c in ("offline", "online")},
        "tours": [{"complete": True}],
    }
    checks = env_checks(env)
    assert checks["gain > 2 SE"] and checks["routes differ ≥ 4/5"]
    assert checks["AUC ≥ 0.9 online"] is False  # the south band fails it
    assert checks["order learnable offline"] and checks["Spearman ≥ 0.5 online"]
    assert env_checks({**env, "gain": None, "tours": []})["gain > 2 SE"] is None


def test_the_report_says_every_target(tmp_path: Path) -> None:
    felt = {"median": dict(COSTS), "iqr": {b: [v - 0.3, v + 0.3] for b, v in COSTS.items()},
            "order": ["north", "south", "direct"], "inf": {b: 0 for b in BANDS}}  # fmt: skip
    row = {"seed": 0, "loss": 0.4, "reranked": True,
           **{c: {"levels": {b: 0.5 for b in BANDS}, "best": "north"} for c in ("offline", "online")}}  # fmt: skip
    env = {
        "felt": {"offline": felt, "online": felt},
        "routes": [row],
        "separability": {
            c: {"north": {"auc": 0.97, "min": 0.95}, "south": {"auc": 0.92, "min": 0.9}}
            for c in ("offline", "online")
        },
        "order": {
            c: [
                {"train": 0, "test": 1, "medians": dict(COSTS), "order": felt["order"], "hit": True}
            ]
            for c in ("offline", "online")
        },
        "spearman": {c: {0: 0.6} for c in ("offline", "online")},
        "sets": [
            {
                "condition": "online",
                "seed": 0,
                "missing": {"south": "stuck at (1.0, -10.0)"},
                "recoveries": 2,
            }
        ],
        "tours": [],
    }
    env["checks"] = env_checks(env)
    result = {"seeds": [0, 1], "samples": 500, "per_band": 8, "weight": 10.0, "envs": {"env1": env}}
    md = write_benchmark(result, tmp_path, "arte sim benchmark --seeds 0,1")
    text = md.read_text()
    assert "| re-ranked (rule) every seed | pass |" in text
    assert "online seed 0: south (stuck at (1.0, -10.0))" in text
    assert (tmp_path / "benchmark.png").stat().st_size > 1000
    data = json.loads((tmp_path / "benchmark.json").read_text())
    assert data["command"].startswith("arte sim benchmark") and math.isclose(data["weight"], 10.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seeds", "5,6"], "independent check"),
        (["--seeds", "3"], "at least two"),
        (["--seeds", "1,x"], "not a seed"),
        (["--seeds", "2,2"], "twice"),
        (["--envs", "env9", "--seeds", "0,1"], "unknown environment"),
    ],
)
def test_the_command_refuses_bad_arguments_before_any_work(
    tmp_path: Path, args: list[str], message: str
) -> None:
    from arte.cli.main import app

    res = CliRunner().invoke(app, ["sim", "benchmark", *args, "--out", str(tmp_path / "b"),
                                   "--cache", str(tmp_path / "c")])  # fmt: skip
    assert res.exit_code == 2, res.output
    assert message in res.output.replace("\n", " ")
    assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir())


@pytest.mark.slow
@pytest.mark.sim
def test_the_check_runs_end_to_end_on_short_tours(tmp_path: Path) -> None:
    from arte.cli.main import app

    res = CliRunner().invoke(app, [
        "sim", "benchmark", "--envs", "env1", "--seeds", "0,1", "--samples", "60",
        "--per-band", "2", "--no-drives", "--tour-seeds", "2", "--workers", "1",
        "--out", str(tmp_path / "b"), "--cache", str(tmp_path / "c"),
    ])  # fmt: skip
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "b" / "benchmark.json").read_text())
    e = data["envs"]["env1"]
    assert set(e["felt"]["offline"]["median"]) == set(BANDS)
    assert e["tours"][0]["seed"] == 2 and "complete" in e["tours"][0]
    assert all(s["missing"] for s in e["sets"])  # 60 samples never reach the road
