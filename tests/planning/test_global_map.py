"""The global costmap keeps what the rolling local costmap has seen: its best views, latest first."""

from __future__ import annotations

import numpy as np
import pytest

from arte.core import Costmap, GridSpec
from arte.core.errors import ConfigError, InputError
from arte.planning import GlobalCostmap, GlobalMapConfig


def _local(origin: tuple[float, float], seed: int, shape: tuple[int, int] = (40, 48)) -> Costmap:
    rng = np.random.default_rng(seed)
    spec = GridSpec(0.25, shape, origin)
    unknown = rng.random(shape) < 0.2
    lethal = rng.random(shape) < 0.05
    cost = rng.random(shape).astype(np.float32)
    unc = np.where(unknown, 1.0, rng.random(shape)).astype(np.float32)
    return Costmap(spec, cost, unc, lethal, unknown)


def _brute(gmap: GlobalCostmap, local: Costmap) -> tuple[np.ndarray, np.ndarray]:
    """Global (row, col) cells whose centre lies in the local grid, and the local cell of each."""
    h, w = gmap.spec.shape
    rc = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), -1).reshape(-1, 2)
    lrc = local.spec.world_to_index(gmap.spec.index_to_world(rc))
    inside = local.spec.contains(lrc)
    return rc[inside], lrc[inside]


def test_a_fuse_copies_the_known_local_cells_by_nearest_cell() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(size_m=20.0))
    local = _local((-6.13, -3.4), 0)
    n = gmap.fuse(local)
    g, lc = _brute(gmap, local)
    cm = gmap.costmap()
    known = ~local.unknown[lc[:, 0], lc[:, 1]]
    assert n == int(gmap.changed.sum()) and n > 0
    gk, lk = g[known], lc[known]
    assert np.array_equal(cm.cost[gk[:, 0], gk[:, 1]], local.cost[lk[:, 0], lk[:, 1]])
    assert np.array_equal(cm.lethal[gk[:, 0], gk[:, 1]], local.lethal[lk[:, 0], lk[:, 1]])
    assert not cm.unknown[gk[:, 0], gk[:, 1]].any()
    # local unknown: still unknown, lethal only where the local cell is lethal
    gu, lu = g[~known], lc[~known]
    assert cm.unknown[gu[:, 0], gu[:, 1]].all()
    assert np.array_equal(cm.lethal[gu[:, 0], gu[:, 1]], local.lethal[lu[:, 0], lu[:, 1]])
    # nothing outside the local footprint changed
    outside = np.ones(gmap.spec.shape, bool)
    outside[g[:, 0], g[:, 1]] = False
    assert cm.unknown[outside].all() and not cm.lethal[outside].any()
    assert gmap.known_fraction == pytest.approx(known.sum() / outside.size)


def test_latest_wins_where_known_and_the_past_stays_elsewhere() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(size_m=30.0))
    first, second = _local((-8.0, -5.0), 1), _local((-3.0, -5.0), 2)  # overlap 7 m along x
    gmap.fuse(first)
    before = gmap.costmap()
    gmap.fuse(second)
    after = gmap.costmap()
    g2, l2 = _brute(gmap, second)
    k2 = ~second.unknown[l2[:, 0], l2[:, 1]]
    assert np.array_equal(after.cost[g2[k2, 0], g2[k2, 1]], second.cost[l2[k2, 0], l2[k2, 1]])
    # cells only the first saw keep its values
    only_first = np.ones(gmap.spec.shape, bool)
    only_first[g2[:, 0], g2[:, 1]] = False
    assert np.array_equal(after.cost[only_first], before.cost[only_first])
    assert np.array_equal(after.unknown[only_first], before.unknown[only_first])
    # an unknown local cell keeps what an earlier fuse knew
    ku = ~k2 & ~before.unknown[g2[:, 0], g2[:, 1]]
    assert ku.any()
    assert np.array_equal(after.cost[g2[ku, 0], g2[ku, 1]], before.cost[g2[ku, 0], g2[ku, 1]])
    # the same map again changes nothing
    assert gmap.fuse(second) == 0 and not gmap.changed.any()


def test_the_best_observed_view_of_a_cell_wins_and_equal_views_follow_the_latest() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(size_m=20.0, observed_tolerance=0.05))
    spec = GridSpec(0.25, (8, 8), (-1.0, -1.0))
    z = np.zeros((8, 8), np.float32)
    no = np.zeros((8, 8), bool)

    def local(cost: float, seen: float) -> Costmap:
        return Costmap(spec, z + cost, z + 0.2, no, no, z + seen)

    gmap.fuse(local(0.7, 0.9))  # seen close: the footprint 90 % observed
    gmap.fuse(local(0.45, 0.6))  # at the local map's edge: part of the footprint outside it
    cm = gmap.costmap()
    inside = ~cm.unknown
    assert np.allclose(cm.cost[inside], 0.7) and np.allclose(cm.observed[inside], 0.9)  # type: ignore[index]
    gmap.fuse(local(0.72, 0.87))  # as good a view, within the tolerance: the newer model wins
    assert np.allclose(gmap.costmap().cost[inside], 0.72)
    gmap.fuse(local(0.3, 1.0))  # a better view wins
    assert np.allclose(gmap.costmap().cost[inside], 0.3)
    gmap.fuse(local(0.9, 0.9))  # now 0.9 is worse than the best by more than the tolerance
    assert np.allclose(gmap.costmap().cost[inside], 0.3)
    # a costmap that does not say how well it saw counts as seen whole
    gmap.fuse(Costmap(spec, z + 0.5, z, no, no))
    assert np.allclose(gmap.costmap().cost[inside], 0.5)
    with pytest.raises(ConfigError, match="observed_tolerance"):
        GlobalMapConfig(observed_tolerance=2.0)


def test_maps_off_the_grid_or_bad_input() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(size_m=10.0), center_xy=(100.0, 0.0))
    assert gmap.fuse(_local((-5.0, -5.0), 3)) == 0  # entirely outside
    part = gmap.fuse(_local((103.0, -2.0), 4))  # overhangs the right edge
    assert part > 0 and gmap.costmap().unknown[:, :50].all()
    with pytest.raises(InputError, match="takes a Costmap"):
        gmap.fuse("costmap")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="finite"):
        GlobalCostmap(center_xy=(float("nan"), 0.0))
    for kw in ({"resolution_m": 0.0}, {"size_m": -1.0}, {"size_m": 1e6, "resolution_m": 0.01}):
        with pytest.raises(ConfigError):
            GlobalMapConfig(**kw)  # type: ignore[arg-type]


def test_a_returned_costmap_is_a_snapshot() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(size_m=20.0))
    gmap.fuse(_local((-6.0, -6.0), 5))
    snap = gmap.costmap()
    copy = snap.cost.copy()
    gmap.fuse(_local((-6.0, -6.0), 6))
    assert np.array_equal(snap.cost, copy)


def test_clear_footprint_clears_the_body_and_keeps_it_clear() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(0.1, 10.0))
    spec = GridSpec(0.1, gmap.spec.shape, gmap.spec.origin_xy)
    h, w = spec.shape
    every = Costmap(spec, np.zeros((h, w), np.float32), np.zeros((h, w), np.float32),
                    np.ones((h, w), np.bool_), np.zeros((h, w), np.bool_))  # fmt: skip
    gmap.fuse(every)
    # a 1.0 x 0.6 m body at (1.02, 2.03) (no cell centre on its edge), heading 90 degrees:
    # 0.6 m along x, 1.0 m along y, grown by half a cell
    n = gmap.clear_footprint((1.02, 2.03), np.pi / 2, 1.0, 0.6)
    gx, gy = spec.cell_centers()
    body = (np.abs(gx - 1.02) <= 0.35) & (np.abs(gy - 2.03) <= 0.55)
    assert n == body.sum() and np.array_equal(gmap.changed, body)
    lethal = gmap.costmap().lethal
    assert not lethal[body].any() and lethal[~body].all()
    assert np.array_equal(gmap.traversed, body)
    # later fuses saying lethal do not undo it; clearing again clears nothing new
    gmap.fuse(every)
    assert not gmap.costmap().lethal[body].any()
    assert gmap.clear_footprint((1.02, 2.03), np.pi / 2, 1.0, 0.6) == 0
    with pytest.raises(InputError):
        gmap.clear_footprint((np.nan, 0.0), 0.0, 1.0, 0.6)


def test_a_blocked_strip_stays_lethal_until_the_body_stands_on_it() -> None:
    gmap = GlobalCostmap(GlobalMapConfig(0.1, 10.0))
    spec = GridSpec(0.1, gmap.spec.shape, gmap.spec.origin_xy)
    h, w = spec.shape
    free = Costmap(spec, np.full((h, w), 0.2, np.float32), np.zeros((h, w), np.float32),
                   np.zeros((h, w), np.bool_), np.zeros((h, w), np.bool_))  # fmt: skip
    gmap.fuse(free)
    # a 1.0 x 0.6 m body at (0.02, 0.03) heading +x: the strip 0.5 m deep before its front,
    # x in [0.52, 1.02], y within 0.3 m of 0.03, grown by half a cell
    n = gmap.block_ahead((0.02, 0.03), 0.0, 1.0, 0.6, 0.5)
    gx, gy = spec.cell_centers()
    strip = (gx >= 0.47) & (gx <= 1.07) & (np.abs(gy - 0.03) <= 0.35)
    assert n == strip.sum() > 0 and np.array_equal(gmap.changed, strip)
    assert np.array_equal(gmap.blocked, strip)
    assert np.array_equal(gmap.costmap().lethal, strip)
    # the LiDAR saying free ground does not undo it
    gmap.fuse(free)
    assert np.array_equal(gmap.costmap().lethal, strip)
    # backing: the strip behind its back
    back = gmap.block_ahead((0.02, 0.03), 0.0, 1.0, 0.6, -0.5)
    behind = (gx >= -1.03) & (gx <= -0.43) & (np.abs(gy - 0.03) <= 0.35)
    assert back == behind.sum() and gmap.blocked[behind].all()
    # the body standing on it: traversable again, and free after the next fuse
    gmap.clear_footprint((0.8, 0.03), 0.0, 1.0, 0.6)
    gmap.fuse(free)
    body = (np.abs(gx - 0.8) <= 0.55) & (np.abs(gy - 0.03) <= 0.35)
    assert not gmap.costmap().lethal[body].any() and not gmap.blocked[body].any()
    assert gmap.costmap().lethal[strip & ~body].all()
    with pytest.raises(InputError):
        gmap.block_ahead((0.0, 0.0), 0.0, 1.0, 0.6, 0.0)
