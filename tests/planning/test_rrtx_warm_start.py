"""RRTx's warm start: the coarse-grid seed path, and a first solve that reaches the grid optimum
within a fixed sample count where uniform sampling does not connect yet."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from arte.core.errors import ConfigError
from arte.core.types import GridSpec
from arte.planning import CostField, PlannerConfig, RRTx, grid_path, path_cost
from arte.planning.rrtx import coarse_seed_path
from tests.planning.conftest import make_costmap
from tests.planning.test_rrtx import crosses_lethal


def _wall_field(gap_rows: slice) -> CostField:
    """10 m × 10 m at 0.1 m, unit 2 everywhere, a wall of invalid cells at columns 48–51
    (one block of 4) with the rows `gap_rows` left open."""
    unit = np.full((100, 100), 2.0)
    unit[:, 48:52] = np.inf
    unit[gap_rows, 48:52] = 2.0
    return CostField(GridSpec(0.1, (100, 100), (0.0, 0.0)), 10.0, (unit - 1.0) / 10.0, unit)


def test_coarse_seed_runs_from_start_to_goal_over_valid_cells():
    fld = _wall_field(slice(40, 60))  # a 2 m gap: open at any rule
    seed = coarse_seed_path(fld, (1.0, 1.0), (9.0, 9.0), factor=4)
    assert len(seed) >= 3
    assert np.allclose(seed[0], (1.0, 1.0)) and np.allclose(seed[-1], (9.0, 9.0))
    assert math.isfinite(path_cost(fld, seed))
    assert np.all((seed[:, 1] >= 4.0) | (np.abs(seed[:, 0] - 5.0) > 0.4))


def test_a_half_open_block_closes_under_the_half_rule_and_opens_under_any():
    fld = _wall_field(slice(50, 52))  # 2 cells: half of the block rows 48–51
    assert len(coarse_seed_path(fld, (1.0, 5.0), (9.0, 5.0), factor=4, valid=0.5)) == 0
    seed = coarse_seed_path(fld, (1.0, 5.0), (9.0, 5.0), factor=4, valid=0.0)
    assert len(seed) >= 3
    at_wall = seed[np.abs(seed[:, 0] - 5.0) < 0.3]
    assert len(at_wall) and np.all(np.abs(at_wall[:, 1] - 5.0) < 0.4)


def test_coarse_seed_rejects_bad_arguments():
    fld = _wall_field(slice(40, 60))
    with pytest.raises(ConfigError):
        coarse_seed_path(fld, (1.0, 1.0), (9.0, 9.0), factor=0)
    with pytest.raises(ConfigError):
        coarse_seed_path(fld, (1.0, 1.0), (9.0, 9.0), valid=1.0)


def _serpentine() -> tuple:
    """30 m × 30 m at 0.1 m, smooth costs, two walls with their gaps at opposite ends: the
    optimum snakes through both, far from the straight line."""
    cells = 300
    noise = gaussian_filter(np.random.default_rng(0).standard_normal((cells, cells)), 15)
    cost = (noise - noise.min()) / (noise.max() - noise.min())
    lethal = np.zeros((cells, cells), np.bool_)
    lethal[:, 96:104] = True
    lethal[260:272, 96:104] = False
    lethal[:, 196:204] = True
    lethal[28:40, 196:204] = False
    return make_costmap(cost, lethal), (2.0, 2.0), (28.0, 28.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_warm_first_solve_is_within_1_05_of_the_grid_optimum(seed):
    cm, start, goal = _serpentine()
    ref = grid_path(CostField.from_costmap(cm), start, goal).cost
    p = RRTx(cm, goal, seed=seed)
    cost = p.plan(start, max_samples=1000, warm_start=True)
    assert p.samples == 1000
    assert cost / ref <= 1.05
    path = p.path()
    assert not crosses_lethal(cm, path)
    assert cost == pytest.approx(path_cost(p.field, path))


def test_warm_start_is_deterministic():
    cm, start, goal = _serpentine()
    a, b = RRTx(cm, goal, seed=3), RRTx(cm, goal, seed=3)
    a.plan(start, max_samples=600, warm_start=True)
    b.plan(start, max_samples=600, warm_start=True)
    assert np.array_equal(a.path(), b.path())
    assert np.array_equal(a.nodes(), b.nodes())


def test_a_budget_smaller_than_the_seed_spends_only_the_budget():
    cm, start, goal = _serpentine()
    p = RRTx(cm, goal, seed=0)
    p.plan(start, max_samples=20, warm_start=True)
    assert p.samples == 20
    assert p.n_nodes <= 21


def test_repair_after_a_warm_start_stays_consistent_and_detours():
    """Close the first wall's gap after a warm start: the tree repairs to a path around it
    (none here: both walls span the map, so the path must vanish), then reopening restores
    it; after settle() every node matches a from-scratch Dijkstra over the graph."""
    cm, start, goal = _serpentine()
    p = RRTx(cm, goal, PlannerConfig(epsilon=1e-9), seed=0)
    c0 = p.plan(start, max_samples=1500, warm_start=True)
    assert math.isfinite(c0)
    closed = cm.lethal.copy()
    closed[260:272, 96:104] = True
    p.update_costmap(make_costmap(cm.cost, closed))
    assert p.path_cost() == math.inf and len(p.path()) == 0
    p.update_costmap(cm)
    assert p.path_cost() == pytest.approx(c0, rel=1e-9)
    p.settle()
    assert p.consistency_error() <= 1e-6
