"""The map kept from an earlier tour: stored and read back, priced on a schedule, fused into the
planner's map before the drive has seen that ground, and kept beside a tour's samples."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from arte.core.errors import ConfigError, InputError
from arte.core.types import GridSpec
from arte.costmap.build import mean_costmap
from arte.pipeline import Arte, ArteConfig
from arte.runners.prior_map import PriorMap, PriorPricing


def _prior(seed: int = 0, shape: tuple[int, int] = (120, 160)) -> PriorMap:
    rng = np.random.default_rng(seed)
    h, w = shape
    known = rng.random(shape) < 0.7
    cn = (rng.random((3, h, w)) * known).astype(np.float32)
    lethal = known & (rng.random(shape) < 0.02)
    return PriorMap(GridSpec(0.05, shape, (-3.0, -2.5)), cn, known, lethal)


def test_a_prior_map_reads_back_as_written_and_a_bad_one_is_named(tmp_path: Path) -> None:
    prior = _prior()
    back = PriorMap.load(prior.save(tmp_path / "m.npz"))
    assert back.spec == prior.spec
    assert np.array_equal(back.cn, prior.cn) and back.cn.dtype == np.float32
    assert np.array_equal(back.known, prior.known) and np.array_equal(back.lethal, prior.lethal)
    assert not list(tmp_path.glob("*.tmp.npz"))  # written under a new name, then renamed
    with pytest.raises(InputError, match="missing"):
        PriorMap.load(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a map")
    with pytest.raises(InputError, match=r"bad\.npz: not a prior map"):
        PriorMap.load(tmp_path / "bad.npz")
    with pytest.raises(InputError, match="layers must be"):
        PriorMap(prior.spec, prior.cn[:, :-1], prior.known, prior.lethal)
    with pytest.raises(InputError, match="finite"):
        PriorMap(prior.spec, np.full_like(prior.cn, np.nan), prior.known, prior.lethal)


def test_the_prior_is_priced_first_then_only_after_learning_and_its_period() -> None:
    prior = _prior()
    arte = Arte(ArteConfig(method="mean"))
    try:
        pricing = PriorPricing(prior, period_s=2.0)
        first = pricing.due_costmap(arte, 0.0)
        assert first is not None and pricing.pricings == 1
        # the Mean rule without a model: the costmap of the prior's own layers, with the
        # loop's costmap settings
        ref = mean_costmap(prior.cn, prior.known, prior.lethal, prior.spec, arte.config.costmap)
        assert np.array_equal(first.cost, ref.cost) and np.array_equal(first.unknown, ref.unknown)
        assert np.array_equal(first.lethal, ref.lethal)
        assert pricing.due_costmap(arte, 5.0) is None  # nothing learned: nothing to redo
        arte.step_count += 1  # the loop's counter of learning steps
        assert pricing.due_costmap(arte, 1.0) is None  # learned, but within the period
        assert pricing.due_costmap(arte, 2.5) is not None and pricing.pricings == 2
        assert pricing.due_costmap(arte, 9.0) is None
    finally:
        arte.close()
    with pytest.raises(InputError, match="period"):
        PriorPricing(prior, period_s=-1.0)


def test_what_the_drive_saw_is_laid_over_the_prior_from_the_second_pricing_on() -> None:
    from arte.mapping.config import GridMapConfig
    from arte.mapping.gridmap import GridMap

    seen = GridMap(GridMapConfig(size_m=6.0), center_xy=(0.0, 0.0))
    h, w = seen.spec.shape
    rng = np.random.default_rng(3)
    known = rng.random((h, w)) < 0.6
    cn = (rng.random((3, h, w)) * known).astype(np.float32)
    prior = PriorMap(seen.spec, cn, known, known & (rng.random((h, w)) < 0.02))
    # the drive sees a patch of ground the tour knew differently: a raised block
    xs, ys = np.meshgrid(np.arange(-1.0, 1.0, 0.02), np.arange(-1.0, 1.0, 0.02))
    z = np.where((np.abs(xs) < 0.4) & (np.abs(ys) < 0.4), 0.3, 0.0)
    seen.insert(np.column_stack([xs.ravel(), ys.ravel(), z.ravel()]).astype(np.float32))
    over = prior.overlaid(PriorMap.from_gridmap(seen))
    view = PriorMap.from_gridmap(seen)
    assert np.array_equal(over.known, prior.known | view.known)
    assert np.array_equal(over.cn[:, view.known], view.cn[:, view.known])  # the drive's view wins
    rest = ~view.known
    assert np.array_equal(over.cn[:, rest], prior.cn[:, rest])  # elsewhere the tour's
    assert np.array_equal(over.lethal[rest & ~view.lethal], prior.lethal[rest & ~view.lethal])
    arte = Arte(ArteConfig(method="mean"))
    try:
        pricing = PriorPricing(prior, period_s=0.0, seen=seen)
        first = pricing.due_costmap(arte, 0.0)  # the first pricing: the prior alone
        ref = mean_costmap(prior.cn, prior.known, prior.lethal, prior.spec, arte.config.costmap)
        assert first is not None and np.array_equal(first.cost, ref.cost)
        arte.step_count += 1
        second = pricing.due_costmap(arte, 1.0)
        ref2 = mean_costmap(over.cn, over.known, over.lethal, over.spec, arte.config.costmap)
        assert second is not None and np.array_equal(second.cost, ref2.cost)
        assert not np.array_equal(second.cost, first.cost)
    finally:
        arte.close()
    other = GridMap(GridMapConfig(size_m=8.0), center_xy=(0.0, 0.0))
    with pytest.raises(InputError, match="prior's grid"):
        PriorPricing(prior, seen=other)
    with pytest.raises(InputError, match="must have its grid"):
        prior.overlaid(PriorMap.from_gridmap(other))


def test_the_table2_spec_names_its_prior_and_keeps_older_identities() -> None:
    pytest.importorskip("mujoco")
    from arte.experiments.table2 import Table2Spec

    plain = Table2Spec("env1", "eru", 0)
    assert "prior" not in plain.identity() and not plain.key().endswith("tour")
    toured = replace(plain, prior="tour")
    assert toured.identity()["prior"] == "tour" and toured.key() == "env1-eru-t0-prior-tour"
    assert Table2Spec.from_identity(toured.identity()) == toured
    with pytest.raises(ConfigError, match="prior must be None or 'tour'"):
        Table2Spec("env1", "eru", 0, prior="map")


def test_a_drive_with_a_prior_knows_ground_its_local_map_never_saw() -> None:
    pytest.importorskip("mujoco")
    from arte.experiments.table2 import seen_map_observer
    from arte.runners.episode import NavigateConfig, navigate
    from arte.runners.truth import world_grid_map
    from arte.sim import Rock
    from tests.sim.conftest import flat_world

    rock = Rock(4.0, 0.0, 0.8, 0.6)  # 14 m ahead of the start (-10, 0): beyond the local map
    cfg = replace(NavigateConfig(), max_time_s=60.0)

    def world():  # type: ignore[no-untyped-def]
        w = flat_world(rocks=(rock,))
        w.goal = (8.0, 0.0)
        return w

    # the tour: one drive start to goal, every scan kept in a map of the whole world
    w = world()
    arte = Arte(ArteConfig(method="mean", robot=w.robot.geometry()))
    gmap = world_grid_map(w)
    navigate(w, arte, cfg, seed=0, observers=[seen_map_observer(arte, gmap)])
    arte.close()
    prior = PriorMap.from_gridmap(gmap)
    assert prior.lethal.any()  # the rock

    short = replace(cfg, max_time_s=2.0)
    runs = {}
    for name, p in (("none", None), ("tour", prior)):
        arte = Arte(ArteConfig(method="mean", robot=w.robot.geometry()))
        runs[name] = navigate(world(), arte, short, seed=0, prior=p)
        arte.close()
    # two seconds from the start: only the prior knows the rock, 14 m ahead (odometry frame:
    # it starts at the start, heading +x)
    rc = runs["tour"].costmap.spec.world_to_index(np.array([[14.0, 0.0]]))[0]
    assert runs["tour"].costmap.lethal[rc[0] - 3 : rc[0] + 4, rc[1] - 3 : rc[1] + 4].any()
    assert not runs["none"].costmap.lethal[rc[0] - 3 : rc[0] + 4, rc[1] - 3 : rc[1] + 4].any()
    assert not runs["none"].costmap.unknown.all()
    known = {k: float((~r.costmap.unknown).mean()) for k, r in runs.items()}
    assert known["tour"] > known["none"]
    assert runs["tour"].timings_ms["prior"]["n"] == 1  # the Mean rule learns nothing
    assert "prior" not in runs["none"].timings_ms


def test_a_tour_keeps_its_map_beside_its_samples_and_a_set_without_one_is_redone(
    tmp_path: Path,
) -> None:
    pytest.importorskip("mujoco")
    from arte.runners.samples import cache_path, collect_sets, map_path

    sets = collect_sets(["env2"], ["online"], [0], 20, tmp_path, maps=True)
    path = cache_path(tmp_path, "env2", "online", 0, 20)
    prior = PriorMap.load(map_path(path))
    assert map_path(path).name.endswith("-map.npz") and 0 < prior.known_fraction < 1
    # the map covers the samples the tour took (their places are odometry xy; a patch's
    # centre cell may have had no return)
    rc = prior.spec.world_to_index(sets[("env2", "online", 0)].xy)
    assert prior.spec.contains(rc).all() and prior.known[rc[:, 0], rc[:, 1]].mean() >= 0.8
    map_path(path).unlink()
    collect_sets(["env2"], ["online"], [0], 20, tmp_path)  # no map asked: the set is enough
    assert not map_path(path).exists()
    again = collect_sets(["env2"], ["online"], [0], 20, tmp_path, maps=True)
    assert map_path(path).exists()
    assert np.array_equal(again[("env2", "online", 0)].costs, sets[("env2", "online", 0)].costs)
    # `arte navigate --prior` drives from it (the Mean rule: one pricing)
    import json

    from typer.testing import CliRunner

    from arte.cli.main import app

    out = tmp_path / "nav"
    res = CliRunner().invoke(app, ["navigate", "--env", "env2", "--method", "mean", "--max-time",
                                   "2", "--prior", str(map_path(path)), "--out", str(out)])  # fmt: skip
    assert res.exit_code == 1, res.output  # a timeout after 2 s: not at the goal
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["prior_map"] is True
    assert summary["timings_ms"]["prior"]["n"] == 1
