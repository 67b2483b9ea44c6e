from __future__ import annotations

import math

import numpy as np
import pytest

from arte.core.errors import ConfigError, InputError
from arte.planning import CostField, PlannerConfig, path_cost
from tests.planning.conftest import make_costmap


def test_uniform_cost_is_length_times_one_plus_w_c():
    cm = make_costmap(np.full((50, 80), 0.3))
    f = CostField.from_costmap(cm, PlannerConfig(weight=10.0))
    poly = np.array([[0.55, 0.55], [7.3, 4.1], [2.0, 4.9]])
    length = float(np.sum(np.hypot(*np.diff(poly, axis=0).T)))
    assert path_cost(f, poly) == pytest.approx(length * 4.0, rel=1e-6)


def test_cost_splits_exactly_between_cells():
    cost = np.zeros((10, 10))
    cost[:, 5:] = 1.0  # x >= 0.5 m costs 1
    f = CostField.from_costmap(make_costmap(cost), PlannerConfig(weight=10.0))
    # 0.2 m on free cells then 0.3 m on costly ones
    assert path_cost(f, np.array([[0.3, 0.55], [0.8, 0.55]])) == pytest.approx(0.2 + 0.3 * 11)


def test_lethal_unknown_and_off_map_are_invalid():
    cost = np.zeros((20, 20))
    lethal = np.zeros((20, 20), np.bool_)
    lethal[10, 10] = True
    unknown = np.zeros((20, 20), np.bool_)
    unknown[5, :] = True
    cm = make_costmap(cost, lethal, unknown)
    flat = {"unknown_quantile": None, "inscribed_radius_m": 0.0, "inflation_radius_m": 0.0}
    f = CostField.from_costmap(cm, PlannerConfig(unknown_cost=0.5, **flat))
    # a segment that only clips the lethal cell's corner is invalid too
    assert path_cost(f, np.array([[0.95, 1.12], [1.12, 0.95]])) == math.inf
    assert path_cost(f, np.array([[0.5, 0.05], [0.5, 1.0]])) == pytest.approx(0.95 + 0.1 * 5)
    f_none = CostField.from_costmap(cm, PlannerConfig(unknown_cost=None, **flat))
    assert path_cost(f_none, np.array([[0.5, 0.05], [0.5, 1.0]])) == math.inf
    assert path_cost(f, np.array([[0.5, 0.5], [2.5, 0.5]])) == math.inf
    assert path_cost(f, np.zeros((0, 2))) == math.inf


@pytest.mark.parametrize(
    "kw",
    [{"weight": -1.0}, {"unknown_cost": 1.5}, {"steer_m": 0.0}, {"robot_bias": 1.0}],
)
def test_config_is_validated(kw):
    with pytest.raises(ConfigError):
        PlannerConfig(**kw)


def test_bad_polyline_shape():
    f = CostField.from_costmap(make_costmap(np.zeros((5, 5))))
    with pytest.raises(InputError):
        path_cost(f, np.zeros((3, 3)))
