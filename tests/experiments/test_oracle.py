"""The Oracle costmap: terrain classes probed in the real simulator, then read off a costmap;
the route a drive took."""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arte.core.costmap import Costmap
from arte.core.types import GridSpec
from arte.experiments.table2 import route_band
from arte.experiments.table2.records import Route


def test_a_route_is_the_band_its_middle_stretch_keeps_to() -> None:
    x = np.linspace(-18, 18, 200)
    direct = np.column_stack([x, 0.3 * np.sin(x)])
    north = np.column_stack([x, np.where(np.abs(x) < 13, 10.0, 0.0)])
    assert route_band(direct).band == "road"
    assert route_band(direct + np.array([0.0, 4.0])).band == "north of the road"  # 4 m aside
    assert route_band(north) == Route("north", 10.0)
    assert route_band(-north).band == "south"
    assert route_band(np.column_stack([np.linspace(-18, -12, 20), np.zeros(20)])).band == "none"


@pytest.mark.sim
@pytest.mark.timeout(300)
def test_the_oracle_probes_each_class_and_paints_its_felt_cost_on_the_costmap() -> None:
    pytest.importorskip("mujoco")
    from arte.experiments.oracle import OracleCost
    from arte.pipeline.config import ArteConfig
    from arte.runners.tour import robot_geometry
    from arte.runners.truth import probe_classes, terrain_classes
    from arte.sim import make_world
    from arte.supervision.cost import CostBins

    world = make_world("env1", "online", 0)
    cfg = ArteConfig(method="mean", robot=robot_geometry(world))
    truth = probe_classes(world, cfg, seed=0, per_class=2)
    names = set(truth.names)
    # env1's road is gravel, its detours firm ground; both are probed, two places each
    assert {"gravel/-", "firm/-"} <= names and truth.probes.shape == (len(names), 2)
    felt = dict(zip(truth.names, truth.felt, strict=True))
    assert np.isfinite(felt["gravel/-"]) and np.isfinite(felt["firm/-"])
    # after the rain the washed-out road feels worse than the firm detours (docs/sim.md)
    assert felt["gravel/-"] > felt["firm/-"]

    bins = CostBins.fit(np.linspace(0.0, 2.0 * max(truth.felt[np.isfinite(truth.felt)]), 50), 10)
    spec = GridSpec(0.1, (40, 40), (-2.0, -2.0))  # odometry frame, around the start
    lethal = np.zeros(spec.shape, bool)
    lethal[5, 5] = True
    base = Costmap(
        spec, np.full(spec.shape, 0.5, np.float32), np.ones(spec.shape, np.float32), lethal,
        np.ones(spec.shape, bool),
    )  # fmt: skip

    cm = OracleCost(truth, bins, world).costmap(base)
    assert not cm.unknown.any() and cm.lethal[5, 5] and cm.lethal.sum() == 1
    # every cell holds its terrain class's felt cost on the bins' class scale
    gx, gy = spec.cell_centers()
    w = world.odom_to_world().transform_points(
        np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    )
    r, c = world.terrain.nearest_index(w[:, 0], w[:, 1])
    cls = terrain_classes(world.terrain)[r, c]
    lut = truth.class_felt()
    expect = bins.classify(np.array([lut[int(k)] for k in cls])) / (bins.k - 1)
    np.testing.assert_allclose(cm.cost.ravel(), expect, atol=1e-6)


@pytest.mark.sim
@pytest.mark.timeout(600)  # collects two short tours and probes both conditions (about a minute)
def test_the_offline_oracle_drives_the_online_world_on_the_offline_condition_s_truth(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("mujoco")
    from arte.experiments.oracle import OracleCost
    from arte.experiments.table2 import Table2Run, Table2Spec, run_table2
    from arte.experiments.table2 import run as run_mod
    from arte.experiments.table2.routes import BAND_RECTS
    from arte.pipeline.config import ArteConfig
    from arte.runners import truth as truth_mod
    from arte.runners.tour import robot_geometry
    from arte.sim import make_world

    # short tours (20 samples) of env1 seed 0, collected into the test's own cache on a fresh
    # machine (seconds), linked from the shared one if there
    shared = Path(__file__).resolve().parents[2] / "runs" / "cache"
    cache = tmp_path / "cache"
    cache.mkdir()
    for f in shared.glob("env1-o*line-s0-n20-*.npz"):
        (cache / f.name).symlink_to(f)
    world = make_world("env1", "online", 0)
    cfg = replace(ArteConfig(method="mean", seed=0), robot=robot_geometry(world))
    probe = partial(truth_mod.cached_oracle, per_class=2)  # two probes a class: seconds
    offline = probe("env1", 0, cfg, cache, condition="offline")
    online = probe("env1", 0, cfg, cache)
    # each condition's own file, the condition in its name; the online one's name as always
    off_file = truth_mod.oracle_cache_path("env1", 0, cache, "offline")
    assert off_file.is_file() and off_file.name.startswith("oracle1-env1-offline-s0-n16-")
    on_file = truth_mod.oracle_cache_path("env1", 0, cache)
    assert on_file.is_file() and on_file.name.startswith("oracle1-env1-online-s0-n16-")
    # the same layout (the same classes at the same places), other physical parameters: the rain
    # washes the road's fines out, so its gravel is felt far harsher online than offline
    np.testing.assert_array_equal(offline.classes, online.classes)
    felt_off = dict(zip(offline.names, offline.felt, strict=True))
    felt_on = dict(zip(online.names, online.felt, strict=True))
    assert np.isfinite(felt_off["gravel/-"]) and felt_on["gravel/-"] > 1.5 * felt_off["gravel/-"]

    used: list[tuple[truth_mod.OracleTruth, Any, str]] = []

    class Spy(OracleCost):
        def __init__(self, truth: truth_mod.OracleTruth, bins: Any, world: Any) -> None:
            used.append((truth, bins, world.name))
            super().__init__(truth, bins, world)

    monkeypatch.setattr(run_mod, "cached_oracle", probe)  # reads the files made above
    monkeypatch.setattr(run_mod, "OracleCost", Spy)
    spec = Table2Spec(
        "env1", "offline-oracle", 0, offline_samples=20, online_samples=20, set_size=20,
        max_time_s=3.0, places=10, n_boot=50, heldout=False, cache_dir=str(cache),
    )  # fmt: skip
    run = Table2Run.from_json(run_table2(spec))
    # it drove the online world on the offline truth, learning nothing, with no model to score
    assert len(used) == 1 and used[0][2] == "env1/online"
    np.testing.assert_array_equal(used[0][0].felt, offline.felt)
    assert run.method == "offline-oracle" and run.reason == "timeout" and run.learning_steps == 0
    assert run.accuracy == {"before_drive": {}, "after_run": {}}
    assert run.pmi["top5"]["z"] > 0 and run.route is not None
    assert run.band_costs is not None and set(run.band_costs["final"]) == set(BAND_RECTS)
    # its final costmap holds only the offline truth's class levels (on the trial's bins)
    level = truth_mod.truth_levels(np.array(list(offline.class_felt().values())), used[0][1])
    levels = set(np.round(np.where(np.isfinite(level), level, 1.0), 6))
    pred = np.asarray(run.costmap.final.pred)
    assert set(np.round(pred[np.isfinite(pred)], 6)) <= levels
