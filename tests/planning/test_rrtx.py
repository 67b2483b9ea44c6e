from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.planning import CostField, PlannerConfig, RRTx, grid_path, path_cost
from tests.planning.conftest import make_costmap, random_costmap


def crosses_lethal(cm: Costmap, path: np.ndarray) -> bool:
    """Sample every segment at res/20 against the lethal mask."""
    step = cm.spec.resolution_m / 20
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / step)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        rc = cm.spec.world_to_index(pts)
        if cm.lethal[rc[:, 0], rc[:, 1]].any():
            return True
    return False


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paths_never_cross_lethal_cells(seed):
    cm = random_costmap(seed)
    p = RRTx(cm, (9.5, 9.5), seed=seed)
    cost = p.plan((0.5, 0.5), max_samples=3000)
    path = p.path()
    assert math.isfinite(cost) and len(path) >= 2
    assert np.allclose(path[0], (0.5, 0.5)) and np.allclose(path[-1], (9.5, 9.5))
    assert not crosses_lethal(cm, path)
    assert cost == pytest.approx(path_cost(p.field, path))


def test_cost_approaches_the_grid_optimum_with_more_samples():
    cm = random_costmap(3, cells=200)
    start, goal = (0.5, 0.5), (19.5, 19.5)
    ref = grid_path(CostField.from_costmap(cm), start, goal).cost
    p = RRTx(cm, goal, seed=0)
    r1k = p.plan(start, max_samples=1000) / ref
    r20k = p.plan(start, max_samples=19000) / ref
    assert r20k < r1k
    assert r20k <= 1.1


def test_same_seed_same_path():
    cm = random_costmap(4)
    a, b = RRTx(cm, (9.5, 9.5), seed=7), RRTx(cm, (9.5, 9.5), seed=7)
    a.plan((0.5, 0.5), max_samples=1500)
    b.plan((0.5, 0.5), max_samples=1500)
    assert np.array_equal(a.path(), b.path())


def _corridors(block_short: bool) -> Costmap:
    """Two corridors from x = 1 m to x = 9 m around a lethal block: the lower one is shorter.

    Start (0.5, 3) and goal (9.5, 3) sit in the open end columns; `block_short` puts a costly
    (c = 1) patch across the lower corridor."""
    cost = np.zeros((60, 100))
    lethal = np.zeros((60, 100), np.bool_)
    lethal[:, 10:90] = True
    lethal[18:24, 10:90] = False  # lower corridor, y in [1.8, 2.4)
    lethal[48:54, 10:90] = False  # upper corridor, y in [4.8, 5.4)
    if block_short:
        cost[18:24, 45:55] = 1.0
    return make_costmap(cost, lethal)


def _mean_y_inside(path: np.ndarray) -> float:
    mid = path[(path[:, 0] > 2.0) & (path[:, 0] < 8.0)]
    return float(mid[:, 1].mean())


def test_replanning_takes_the_detour_after_a_rise_and_the_shortcut_after_a_fall():
    # 0.6 m corridors: no inflation (the inscribed radius would close them)
    cfg = PlannerConfig(steer_m=1.0, robot_radius_m=1.0, inscribed_radius_m=0.0,
                        inflation_radius_m=0.0)  # fmt: skip
    p = RRTx(_corridors(False), (9.5, 3.0), cfg, seed=0)
    p.plan((0.5, 3.0), max_samples=4000)
    assert _mean_y_inside(p.path()) < 3.0  # the short corridor
    p.update_costmap(_corridors(True))
    detour = p.path()
    assert _mean_y_inside(detour) > 4.0  # the long corridor, now cheaper
    assert not crosses_lethal(_corridors(True), detour)
    # the detour is near the from-scratch optimum on the new field
    ref = grid_path(p.field, (0.5, 3.0), (9.5, 3.0)).cost
    assert p.path_cost() <= 1.05 * ref
    p.update_costmap(_corridors(False))
    assert _mean_y_inside(p.path()) < 3.0  # back through the shortcut


def _changed(cm: Costmap, rng: np.random.Generator) -> Costmap:
    gx, gy = cm.spec.cell_centers()
    cost, lethal = cm.cost.copy(), cm.lethal.copy()
    for _ in range(3):
        cx, cy = rng.uniform(0, 10, 2)
        m = (gx - cx) ** 2 + (gy - cy) ** 2 <= rng.uniform(0.3, 1.5) ** 2
        kind = rng.integers(3)
        if kind == 0:
            cost[m] = np.clip(cost[m] + 0.7, 0, 1)
        elif kind == 1:
            cost[m] = np.clip(cost[m] - 0.7, 0, 1)
        else:
            lethal[m] = ~lethal[m]
    lethal[:10, :10] = lethal[-10:, -10:] = False
    return Costmap(cm.spec, cost, cm.uncertainty, lethal, cm.unknown)


@pytest.mark.parametrize("seed", [0, 1])
def test_rewiring_cascade_stays_consistent_with_a_from_scratch_solve(seed):
    rng = np.random.default_rng(seed)
    cm = random_costmap(seed)
    p = RRTx(cm, (9.5, 9.5), PlannerConfig(epsilon=1e-9), seed=seed)
    p.plan((0.5, 0.5), max_samples=2500)
    p.settle()
    assert p.consistency_error() <= 1e-6
    for _ in range(6):
        cm = _changed(cm, rng)
        stats = p.update_costmap(cm)
        assert stats["edges"] > 0
        # the robot's node is consistent right away; the whole graph once the queue is empty
        p.settle()
        assert p.consistency_error() <= 1e-6
        path = p.path()
        if len(path):
            assert not crosses_lethal(cm, path)
            assert p.path_cost() < math.inf


def _advance(path: np.ndarray, dist: float) -> np.ndarray:
    """The point `dist` metres along the polyline (its end if shorter)."""
    for a, b in itertools.pairwise(path):
        d = float(np.hypot(*(b - a)))
        if d >= dist:
            return a + (b - a) * (dist / d)
        dist -= d
    return path[-1]


def test_moving_the_robot_along_the_path_keeps_a_valid_path():
    cm = random_costmap(5)
    goal = (9.5, 9.5)
    p = RRTx(cm, goal, seed=1)
    p.plan((0.5, 0.5), max_samples=3000)
    path = p.path()
    # walk 0.3 m steps along the current path, replanning from each position
    for _ in range(100):
        xy = _advance(path, 0.3)
        p.set_robot((float(xy[0]), float(xy[1])))
        path = p.path()
        assert len(path) >= 2 and np.allclose(path[0], xy) and np.allclose(path[-1], goal)
        assert math.isfinite(p.path_cost()) and not crosses_lethal(cm, path)
    assert float(np.hypot(*(path[0] - goal))) < 1.0


def test_bad_start_or_goal_raise_input_error(uniform_costmap):
    with pytest.raises(InputError, match=r"goal .* outside the map"):
        RRTx(uniform_costmap, (20.0, 5.0))
    p = RRTx(uniform_costmap, (9.0, 9.0))
    with pytest.raises(InputError, match="outside the map"):
        p.plan((-0.1, 5.0), max_samples=10)
    lethal = np.zeros((100, 100), np.bool_)
    lethal[5, 5] = lethal[90, 90] = True
    cm = make_costmap(np.zeros((100, 100)), lethal)
    with pytest.raises(InputError, match=r"goal .* invalid cell"):
        RRTx(cm, (9.05, 9.05))
    with pytest.raises(InputError, match=r"robot position .* invalid cell"):
        RRTx(cm, (9.5, 9.5)).plan((0.55, 0.55), max_samples=10)


def test_no_path_gives_an_empty_path_and_inf_cost():
    lethal = np.zeros((100, 100), np.bool_)
    lethal[:, 50] = True  # a wall across the map
    cm = make_costmap(np.zeros((100, 100)), lethal)
    p = RRTx(cm, (9.0, 5.0), seed=0)
    assert p.plan((1.0, 5.0), max_samples=2000) == math.inf
    assert p.path().shape == (0, 2) and p.path_cost() == math.inf
    assert p.n_nodes > 100  # the tree grew on the goal's side
