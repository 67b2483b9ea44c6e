"""The Oracle costmap: terrain classes probed in the real simulator, then read off a costmap;
the route a drive took."""

from __future__ import annotations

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
    from arte.experiments.data.truth import probe_classes, terrain_classes
    from arte.experiments.drive import robot_geometry
    from arte.experiments.oracle import OracleCost
    from arte.pipeline.config import ArteConfig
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
