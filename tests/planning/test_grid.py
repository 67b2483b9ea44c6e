from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import InputError
from arte.planning import CostField, grid_path, path_cost
from tests.planning.conftest import make_costmap


def test_free_grid_gives_the_octile_distance(uniform_costmap):
    f = CostField.from_costmap(uniform_costmap)
    res = grid_path(f, (0.55, 0.55), (5.55, 2.55))  # 50 cols, 20 rows
    assert res.cost == pytest.approx(0.1 * (30 + 20 * math.sqrt(2)))
    assert res.graph_cost == pytest.approx(res.cost)
    assert np.allclose(res.path[0], (0.55, 0.55)) and np.allclose(res.path[-1], (5.55, 2.55))


def test_grid_goes_around_a_wall_and_no_path_is_empty():
    lethal = np.zeros((50, 50), np.bool_)
    lethal[:45, 25] = True
    f = CostField.from_costmap(make_costmap(np.zeros((50, 50)), lethal))
    res = grid_path(f, (1.0, 1.0), (4.0, 1.0))
    assert res.path[:, 1].max() > 4.5  # over the wall's end
    assert path_cost(f, res.path) == pytest.approx(res.cost)
    lethal[:, 25] = True
    f = CostField.from_costmap(make_costmap(np.zeros((50, 50)), lethal))
    none = grid_path(f, (1.0, 1.0), (4.0, 1.0))
    assert none.path.shape == (0, 2) and none.cost == math.inf


def test_grid_rejects_bad_endpoints(uniform_costmap):
    f = CostField.from_costmap(uniform_costmap)
    with pytest.raises(InputError, match="outside the map"):
        grid_path(f, (-1.0, 0.5), (5.0, 5.0))
    lethal = np.zeros((100, 100), np.bool_)
    lethal[50, 50] = True
    f = CostField.from_costmap(make_costmap(np.zeros((100, 100)), lethal))
    with pytest.raises(InputError, match=r"goal .* invalid cell"):
        grid_path(f, (1.0, 1.0), (5.05, 5.05))
