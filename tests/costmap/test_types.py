from __future__ import annotations

import numpy as np
import pytest

from arte.core import GridSpec, InputError
from arte.costmap import OCC_LETHAL, OCC_UNKNOWN, Costmap

SPEC = GridSpec(0.5, (3, 4), (0.0, 0.0))


def _costmap() -> Costmap:
    cost = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    lethal = np.zeros((3, 4), bool)
    lethal[0, 0] = True
    unknown = np.zeros((3, 4), bool)
    unknown[2, 3] = True
    unknown[0, 0] = True  # lethal wins
    return Costmap(SPEC, cost, np.zeros((3, 4), np.float32), lethal, unknown)


def test_occupancy_grid_convention() -> None:
    occ = _costmap().to_occupancy()
    assert occ.dtype == np.int8
    assert occ[0, 0] == OCC_LETHAL == 100
    assert occ[2, 3] == OCC_UNKNOWN == -1
    free = occ[(occ >= 0) & (occ < 100)]
    assert free.min() >= 0 and free.max() <= 99
    assert occ[0, 1] == round(1 / 11 * 99)
    assert occ[2, 2] == round(10 / 11 * 99)


def test_occupancy_round_trip() -> None:
    cm = _costmap()
    back = Costmap.from_occupancy(SPEC, cm.to_occupancy())
    assert np.array_equal(back.lethal, cm.lethal)
    assert np.array_equal(back.unknown, cm.unknown & ~cm.lethal)
    free = ~cm.lethal & ~cm.unknown
    assert np.allclose(back.cost[free], cm.cost[free], atol=0.51 / 99)


def test_traversal_cost_and_lookup() -> None:
    cm = _costmap()
    t = cm.traversal_cost(unknown_cost=0.7)
    assert np.isinf(t[0, 0]) and t[2, 3] == pytest.approx(0.7)
    # (x, y) = (0.75, 0.25) is row 0, col 1.
    got = cm.cost_at([[0.75, 0.25], [100.0, 0.0]])
    assert got[0] == pytest.approx(cm.cost[0, 1]) and np.isinf(got[1])


def test_costmap_validates_inputs() -> None:
    good = _costmap()
    with pytest.raises(InputError, match=r"cost must be a \(3, 4\) float32"):
        Costmap(SPEC, np.zeros((3, 4)), good.uncertainty, good.lethal, good.unknown)
    with pytest.raises(InputError, match=r"in \[0, 1\]"):
        Costmap(SPEC, good.cost * 2, good.uncertainty, good.lethal, good.unknown)
    with pytest.raises(InputError, match="non-finite"):
        bad = good.cost.copy()
        bad[1, 1] = np.nan
        Costmap(SPEC, bad, good.uncertainty, good.lethal, good.unknown)
    with pytest.raises(InputError, match="occupancy values"):
        Costmap.from_occupancy(SPEC, np.full((3, 4), 101))
    assert Costmap.empty(SPEC).unknown.all()
