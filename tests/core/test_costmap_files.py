"""The one costmap file format: costmaps under prefixes beside other arrays, and the bag
snapshots of the format before it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arte.core.costmap import Costmap, has_costmap, read_costmap, write_costmaps
from arte.core.errors import InputError
from arte.core.types import GridSpec


def _costmap(origin: tuple[float, float] = (-1.0, 2.0)) -> Costmap:
    spec = GridSpec(0.25, (4, 6), origin)
    rng = np.random.default_rng(0)
    lethal = np.zeros(spec.shape, bool)
    lethal[1, 2] = True
    unknown = np.zeros(spec.shape, bool)
    unknown[3] = True
    return Costmap(
        spec, rng.random(spec.shape, np.float32), rng.random(spec.shape, np.float32), lethal,
        unknown,
    )  # fmt: skip


def test_costmaps_under_prefixes_and_extra_arrays_read_back(tmp_path: Path) -> None:
    a, b = _costmap(), _costmap((5.0, -3.0))
    path = write_costmaps(tmp_path / "m.npz", {"final": a, "planner": b}, true_xy=np.ones((3, 2)))
    with np.load(path) as z:
        assert z["final_cost"].dtype == np.float16 and z["true_xy"].shape == (3, 2)
        assert has_costmap(z, "planner") and not has_costmap(z, "other")
        back = read_costmap(z, "planner")
    assert back.spec == b.spec and back.cost.dtype == np.float32
    np.testing.assert_allclose(back.cost, b.cost, atol=1e-3)  # float16 on disk
    assert np.array_equal(back.lethal, b.lethal) and np.array_equal(back.unknown, b.unknown)
    # full precision, no prefix (a bag's snapshot)
    path = write_costmaps(tmp_path / "s.npz", {"": a}, precision=np.float32, stamp_s=1.5)
    with np.load(path) as z:
        exact = read_costmap(z)
        assert float(z["stamp_s"]) == 1.5
    assert np.array_equal(exact.cost, a.cost) and np.array_equal(exact.uncertainty, a.uncertainty)


def test_a_bag_snapshot_of_the_earlier_format_reads_and_a_stranger_is_refused(
    tmp_path: Path,
) -> None:
    cm = _costmap()
    np.savez_compressed(
        tmp_path / "old.npz", cost=cm.cost, uncertainty=cm.uncertainty, lethal=cm.lethal,
        unknown=cm.unknown, origin_xy=np.asarray(cm.spec.origin_xy),
        resolution_m=np.asarray(cm.spec.resolution_m), stamp_s=np.asarray(2.0),
    )  # fmt: skip
    with np.load(tmp_path / "old.npz") as z:
        old = read_costmap(z)
        with pytest.raises(InputError, match="no costmap 'final' here"):
            read_costmap(z, "final")
    assert old.spec == cm.spec and np.array_equal(old.cost, cm.cost)
    with pytest.raises(InputError, match="extra arrays"):
        write_costmaps(tmp_path / "x.npz", {"": cm}, cost=np.zeros(1))


def test_the_observed_layer_is_checked_and_written_where_a_costmap_has_it(tmp_path: Path) -> None:
    from dataclasses import replace

    a = _costmap()
    seen = np.linspace(0, 1, a.cost.size, dtype=np.float32).reshape(a.cost.shape)
    b = replace(a, observed=seen)
    path = write_costmaps(tmp_path / "o.npz", {"with": b, "without": a})
    with np.load(path) as z:
        assert "with_observed" in z and "without_observed" not in z
        back, plain = read_costmap(z, "with"), read_costmap(z, "without")
    assert back.observed is not None and plain.observed is None
    np.testing.assert_allclose(back.observed, seen, atol=1e-3)
    with pytest.raises(InputError, match="observed"):
        replace(a, observed=seen * 2)
    with pytest.raises(InputError, match="observed"):
        replace(a, observed=seen.astype(np.float64))
