"""The shared objective: inflation around lethal cells (Nav2's convention), the unknown rule,
the mission boundary, and one field per costmap."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from arte.core.errors import ConfigError
from arte.planning import CostField, PlannerConfig, RRTx
from arte.planning.field import UNKNOWN_STEP, boundary_mask, unknown_cost
from tests.planning.conftest import make_costmap, random_costmap


def _one_lethal(n: int = 41) -> tuple[np.ndarray, np.ndarray]:
    lethal = np.zeros((n, n), np.bool_)
    lethal[n // 2, n // 2] = True
    return np.zeros((n, n)), lethal


def test_inflation_is_inscribed_then_exponential_decay() -> None:
    cost, lethal = _one_lethal()
    cfg = PlannerConfig(inscribed_radius_m=0.35, inflation_radius_m=1.0, cost_scaling_per_m=3.0)
    f = CostField.from_costmap(make_costmap(cost, lethal), cfg)
    c = 20
    # along the row through the lethal cell: distance d = k * 0.1 m
    for k in range(0, 16):
        got = f.cost[c, c + k]
        d = 0.1 * k
        if d <= 0.35:
            assert got == math.inf, k
        elif d <= 1.0:
            assert got == pytest.approx(math.exp(-3.0 * (d - 0.35))), k
        else:
            assert got == 0.0, k
    # isotropic: the diagonal cell at 0.5 m (3, 4 cells) has the same cost as the one at 5 cells
    assert f.cost[c + 3, c + 4] == pytest.approx(f.cost[c, c + 5])
    # the larger of the terrain cost and the inflation
    cost2 = np.full_like(cost, 0.6)
    f2 = CostField.from_costmap(make_costmap(cost2, lethal), cfg)
    assert f2.cost[c, c + 9] == pytest.approx(0.6)  # exp(-3 * 0.55) = 0.19 < 0.6
    assert f2.cost[c, c + 4] == pytest.approx(math.exp(-0.15))


def test_no_inflation_leaves_only_the_lethal_cells_invalid() -> None:
    cost, lethal = _one_lethal()
    f = CostField.from_costmap(
        make_costmap(cost, lethal), PlannerConfig(inscribed_radius_m=0.0, inflation_radius_m=0.0)
    )
    assert np.array_equal(~np.isfinite(f.cost), lethal)


def test_one_field_per_costmap_and_config() -> None:
    cm = random_costmap(0)
    a = CostField.from_costmap(cm)
    assert CostField.from_costmap(cm) is a  # the same costmap: computed once
    assert CostField.from_costmap(cm, PlannerConfig(weight=5.0)) is not a
    other = random_costmap(0)
    b = CostField.from_costmap(other)
    assert b is not a and np.array_equal(a.cost, b.cost)


def test_the_unknown_rule_follows_the_known_costs() -> None:
    rng = np.random.default_rng(0)
    unknown = np.zeros((50, 50), np.bool_)
    unknown[:, 25:] = True
    cfg = PlannerConfig(unknown_quantile=0.75, unknown_floor=0.2)
    # costly known ground: the unknown cells cost its 75th percentile, rounded up to the step
    cost = rng.uniform(0.5, 0.9, (50, 50))
    cm = make_costmap(cost, unknown=unknown)
    q = np.quantile(cm.cost[~unknown], 0.75)
    got = unknown_cost(cm, cfg)
    assert q <= got < q + UNKNOWN_STEP + 1e-9
    assert round(got / UNKNOWN_STEP, 6) == round(got / UNKNOWN_STEP)
    f = CostField.from_costmap(cm, cfg)
    assert np.all(f.cost[unknown] == got) and f.unknown_value == got
    # easy known ground: the floor
    assert unknown_cost(make_costmap(np.full((50, 50), 0.05), unknown=unknown), cfg) == 0.2
    # lethal cells are not ground: they do not raise the quantile
    lethal = np.zeros((50, 50), np.bool_)
    lethal[:, :20] = True
    easy = np.where(lethal, 1.0, 0.1)
    assert unknown_cost(make_costmap(easy, lethal, unknown), cfg) == 0.2
    # too little known: the flat value; None forbids; no quantile: the flat value
    few = np.ones((50, 50), np.bool_)
    few[0, :10] = False
    assert unknown_cost(make_costmap(cost, unknown=few), cfg) == cfg.unknown_cost
    assert unknown_cost(cm, PlannerConfig(unknown_cost=None)) == math.inf
    assert unknown_cost(cm, PlannerConfig(unknown_quantile=None, unknown_cost=0.3)) == 0.3


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd point in polygon, written independently of the kernel."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return ((crosses & (x < xc)).sum(axis=1) % 2) == 1


def test_the_boundary_mask_keeps_the_cells_wholly_inside() -> None:
    cm = make_costmap(np.zeros((40, 40)))  # 4 m x 4 m from (0, 0)
    tri = ((0.53, 0.52), (3.47, 0.61), (0.58, 3.44))  # no cell corner on an edge
    mask = boundary_mask(cm.spec, tri)
    poly = np.asarray(tri)
    gx, gy = cm.spec.cell_centers()
    whole = np.ones(gx.shape, np.bool_)
    for dx, dy in ((0, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)):
        pts = np.stack([gx.ravel() + 0.05 * dx, gy.ravel() + 0.05 * dy], axis=1)
        whole &= _inside(poly, pts).reshape(gx.shape)
    assert 300 < whole.sum() < 0.5 * 40 * 40
    assert np.array_equal(mask, whole)
    f = CostField.from_costmap(cm, PlannerConfig(boundary_xy=tri))
    assert np.array_equal(np.isfinite(f.cost), whole)


@pytest.mark.parametrize(
    "poly", [((0.0, 0.0), (1.0, 1.0)), ((0, 0), (1, 1), (2, 2)), ((0, 0), (1, 0), (math.nan, 1))]
)
def test_a_bad_boundary_is_refused(poly: tuple) -> None:
    with pytest.raises(ConfigError, match="boundary_xy"):
        PlannerConfig(boundary_xy=poly)


@pytest.mark.parametrize("seed", range(5))
def test_no_path_leaves_the_boundary(seed: int) -> None:
    """Random costmaps, random (possibly concave) boundaries, random start and goal inside it:
    every point of the planned path lies inside the polygon."""
    rng = np.random.default_rng(100 + seed)
    cm = random_costmap(seed)  # 10 m x 10 m
    # a star-shaped polygon around the map's centre, radii 2.5-4.5 m
    k = int(rng.integers(5, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = rng.uniform(2.5, 4.5, k)
    poly = np.stack([5 + rad * np.cos(ang), 5 + rad * np.sin(ang)], axis=1)
    cfg = PlannerConfig(boundary_xy=tuple(map(tuple, poly)))
    f = CostField.from_costmap(cm, cfg)
    ok = np.argwhere(np.isfinite(f.cost))
    assert len(ok) > 100
    ends = cm.spec.index_to_world(ok[rng.choice(len(ok), 2, replace=False)])
    planner = RRTx(cm, tuple(ends[1]), cfg, seed=seed)
    planner.plan(tuple(ends[0]), max_samples=1500)
    path = planner.path()
    assert len(path) >= 2  # found on these draws; every point of it inside, densely
    t = np.linspace(0.0, 1.0, 50)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in pairwise(path)])
    assert _inside(poly, dense).all()
    # and the whole valid set of the field lies inside it
    assert _inside(poly, cm.spec.index_to_world(ok)).all()
