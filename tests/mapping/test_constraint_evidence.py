"""The evidence constraint rule on a small synthetic scene (a ray-cast LiDAR over a flat
ground): a solid block is lethal; a vegetation-like canopy that rays pass through below its
top is not; a far return is not lethal until confirmed; a driven-over cell is not lethal."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arte.core import ConfigError, InputError, Pose
from arte.mapping import GridMap, GridMapConfig

LIDAR_Z = 0.6
CFG = GridMapConfig(size_m=20.0)


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) entry distance of rays o + t d into the box [lo, hi]; inf where they miss."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - o) / d
        tb = (hi - o) / d
    t0 = np.nanmax(np.minimum(ta, tb), axis=1)
    t1 = np.nanmin(np.maximum(ta, tb), axis=1)
    hit = (t1 >= np.maximum(t0, 0.0)) & np.isfinite(t0)
    return np.where(hit, np.maximum(t0, 0.0), np.inf)


def _scan(
    origin: tuple[float, float],
    blocks: list[tuple[float, float, float, float, float]],
    canopy: tuple[float, float, float, float] | None,
    rng: np.random.Generator,
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """A dense LiDAR at `origin` (height LIDAR_Z) over the ground z = 0 with solid boxes
    (x0, x1, y0, y1, top) and a canopy: a thin leafy layer (x0, x1, y0, y1) at 0.44-0.48 m
    that returns 60 % of the rays crossing it and lets the rest through to what lies behind."""
    el = np.radians(np.arange(-15.0, -0.9, 0.5))
    az = np.radians(np.arange(-60.0, 60.0, 0.25))
    e, a = np.meshgrid(el, az)
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)
    o = np.array([origin[0], origin[1], LIDAR_Z])
    t = -LIDAR_Z / d[:, 2]  # the ground
    for x0, x1, y0, y1, top in blocks:
        t = np.minimum(t, _slab(o, d, np.array([x0, y0, 0.0]), np.array([x1, y1, top])))
    if canopy is not None:
        x0, x1, y0, y1 = canopy
        tc = _slab(o, d, np.array([x0, y0, 0.44]), np.array([x1, y1, 0.48]))
        leafy = rng.random(tc.shape) < 0.6
        tc = np.where(leafy, tc + rng.uniform(0.0, 0.02, tc.shape), np.inf)
        t = np.minimum(t, tc)
    keep = t < 12.0
    return (o + t[keep, None] * d[keep]).astype(np.float32), (float(o[0]), float(o[1]), LIDAR_Z)


def _cells(gmap: GridMap, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    cx, cy = gmap.spec.cell_centers()
    return (cx > x0) & (cx < x1) & (cy > y0) & (cy < y1)


BLOCK = (1.5, 2.1, -0.4, 0.4, 0.4)
CANOPY = (1.0, 1.5, 0.6, 1.0)
"""Near enough that no ray reaches the ground under the canopy (the LiDAR's lowest beam meets
the ground 2.24 m out): its cells hold leaves only, flat and solid-looking, and only the rays
that pass below the leaves to the ground behind tell it from a block."""


def _scene(cfg: GridMapConfig, origins: list[tuple[float, float]], seed: int = 0) -> GridMap:
    rng = np.random.default_rng(seed)
    gmap = GridMap(cfg)
    for xy in origins:
        pts, origin = _scan(xy, [BLOCK], CANOPY, rng)
        gmap.insert(pts, origin=origin)
    return gmap


ORIGINS = [(-0.2, 0.0), (-0.1, 0.03), (0.0, -0.03), (0.0, 0.0)]


def test_block_is_lethal_canopy_that_rays_pass_below_is_not() -> None:
    gmap = _scene(CFG, ORIGINS)
    lay = gmap.layers()
    lethal = gmap.constraint_mask(lay)
    block = _cells(gmap, BLOCK[0] + 0.05, BLOCK[1] - 0.05, BLOCK[2] + 0.05, BLOCK[3] - 0.05)
    canopy = _cells(gmap, CANOPY[0], CANOPY[1], CANOPY[2], CANOPY[3]) & lay.known
    assert canopy.sum() > 50
    # the canopy is as tall and as flat as a block: the height rule calls it lethal ...
    height = GridMap(dataclasses.replace(CFG, constraint="height"))
    height.load_state_dict(gmap.state_dict())
    by_height = height.constraint_mask()
    assert by_height[canopy].mean() > 0.5
    # ... but rays run through its column below its top: the evidence rule clears it
    assert lay.pass_through[canopy].mean() > 0
    assert lethal[canopy].mean() < 0.05
    # the block stops every ray: no passes, lethal
    seen = block & lay.known
    assert seen.sum() > 20
    assert lay.pass_through[seen].max() == 0
    assert by_height[seen].mean() > 0.8
    assert np.array_equal(lethal[seen], by_height[seen])


def _far_rock(rng: np.random.Generator) -> np.ndarray:
    """Returns on a flat-topped rock at 8 m (x 8.0-8.3, |y| < 0.3, top 0.4 m; six a cell) and
    on the ground beside and before it (none behind: it hides that)."""
    gx, gy = np.meshgrid(np.arange(7.0, 9.0, 0.02), np.arange(-1.0, 1.0, 0.02))
    g = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    shadow = (g[:, 0] > 7.98) & (np.abs(g[:, 1]) < 0.32 * g[:, 0] / 8.0 + 0.02)
    tx = rng.uniform(8.0, 8.3, 6 * 6 * 12)
    ty = rng.uniform(-0.3, 0.3, tx.size)
    top = np.column_stack([tx, ty, np.full(tx.size, 0.4)])
    return np.concatenate([g[~shadow], top]).astype(np.float32)


def test_a_far_return_is_not_lethal_until_confirmed() -> None:
    far = (8.0, 8.3, -0.3, 0.3)
    rng = np.random.default_rng(1)
    gmap = GridMap(CFG)
    rock = _cells(gmap, far[0] + 0.03, far[1] - 0.03, far[2] + 0.03, far[3] - 0.03)
    pts = _far_rock(rng)
    gmap.insert(pts, origin=(0.0, 0.0, LIDAR_Z))
    lay = gmap.layers()
    seen = rock & lay.known
    assert seen.any()
    # tall and solid-looking (the height rule marks it), but seen from 8 m in one scan only
    assert GridMap.constraint_mask(gmap, lay)[seen].sum() == 0
    h = GridMap(dataclasses.replace(CFG, constraint="height"))
    h.load_state_dict(gmap.state_dict())
    assert h.constraint_mask()[seen].any()
    # confirmed from closer (within confirm_range_m)
    gmap.insert(_far_rock(rng), origin=(4.0, 0.0, LIDAR_Z))
    assert gmap.constraint_mask()[rock].mean() > 0.8
    # or by returns in many scans from afar
    many = GridMap(dataclasses.replace(CFG, confirm_min_scans=4))
    for k in range(4):
        many.insert(_far_rock(rng), origin=(0.0, 0.0, LIDAR_Z))
        lethal = many.constraint_mask()
        assert bool(lethal[rock].mean() > 0.8) is (k == 3)


def test_a_driven_over_cell_is_not_lethal_unless_strong_new_evidence() -> None:
    cfg = dataclasses.replace(CFG, traversed_min_returns=8)
    gmap = _scene(cfg, ORIGINS)
    block = _cells(gmap, BLOCK[0] + 0.05, BLOCK[1] - 0.05, BLOCK[2] + 0.05, BLOCK[3] - 0.05)
    height = GridMap(dataclasses.replace(CFG, constraint="height"))
    height.load_state_dict(gmap.state_dict())
    assert gmap.constraint_mask()[block & gmap.layers().known].mean() > 0.8
    cx = 0.5 * (BLOCK[0] + BLOCK[1])
    marked = gmap.mark_traversed(Pose.from_xyz_rpy(cx, 0.0), (0.3, 0.6))
    lay = gmap.layers()
    under = _cells(gmap, cx - 0.14, cx + 0.14, -0.29, 0.29)
    assert marked >= under.sum() > 0
    assert lay.traversed[under].all()
    assert not lay.traversed[~_cells(gmap, BLOCK[0] - 0.2, BLOCK[1] + 0.2, -0.5, 0.5)].any()
    assert height.constraint_mask()[under].mean() > 0.5  # without the footprint: lethal
    assert not gmap.constraint_mask(lay)[under].any()
    # a yawed footprint covers a rotated rectangle
    g2 = GridMap(CFG)
    g2.mark_traversed((0.0, 0.0, np.pi / 2), (1.0, 0.2))
    t = g2.layers().traversed
    assert t[_cells(g2, -0.08, 0.08, -0.45, 0.45)].all()
    assert not t[_cells(g2, 0.2, 10, -10, 10)].any()
    # strong new evidence: many near returns since the robot left make it lethal again
    rng = np.random.default_rng(5)
    for k in range(10):
        pts, origin = _scan((0.05 * k - 0.5, 0.0), [BLOCK], CANOPY, rng)
        gmap.insert(pts, origin=origin)
        lay = gmap.layers()
        lethal = gmap.constraint_mask(lay)
        assert (lay.near_returns[under & lethal] >= cfg.traversed_min_returns).all()
    strong = under & (lay.near_returns >= cfg.traversed_min_returns)
    assert strong.sum() > 10
    height.load_state_dict(gmap.state_dict())
    by_height = height.constraint_mask()
    assert by_height[strong].mean() > 0.6
    assert np.array_equal(gmap.constraint_mask(lay)[strong], by_height[strong])


def test_without_an_origin_returns_count_as_near_and_no_rays_are_walked() -> None:
    rng = np.random.default_rng(2)
    pts, _ = _scan((0.0, 0.0), [BLOCK], CANOPY, rng)
    gmap = GridMap(CFG)
    gmap.insert(pts)
    lay = gmap.layers()
    assert gmap.rays_walked == 0 and lay.pass_through.max() == 0
    assert np.array_equal(lay.near_returns, lay.count)
    assert np.array_equal(lay.scans, lay.known.astype(np.float32))


def test_height_rule_walks_no_rays_and_evidence_rolls_with_the_map() -> None:
    rng = np.random.default_rng(3)
    pts, origin = _scan((0.0, 0.0), [BLOCK], CANOPY, rng)
    h = GridMap(dataclasses.replace(CFG, constraint="height"))
    h.insert(pts, origin=origin)
    assert h.rays_walked == 0
    gmap = GridMap(CFG)
    gmap.insert(pts, origin=origin)
    assert gmap.rays_walked > 1000
    before = gmap.layers()
    probe = np.array([[1.6, 0.0], [2.3, 1.2]])
    rc = before.spec.world_to_index(probe)
    gmap.move_to((3.0, -2.0))  # both probes stay inside
    after = gmap.layers()
    rc2 = after.spec.world_to_index(probe)
    for name in ("pass_through", "near_returns", "scans"):
        assert np.array_equal(before[name][rc[:, 0], rc[:, 1]], after[name][rc2[:, 0], rc2[:, 1]])
    gmap.move_to((30.0, 0.0))  # everything leaves
    assert gmap.layers().scans.max() == 0


def test_bad_inputs_and_settings_raise() -> None:
    gmap = GridMap(CFG)
    pts = np.zeros((3, 3), np.float32)
    with pytest.raises(InputError, match="origin"):
        gmap.insert(pts, origin=(0.0, np.nan, 0.0))
    with pytest.raises(InputError, match="origin"):
        gmap.insert(pts, origin=(0.0, 1.0))
    with pytest.raises(InputError, match="footprint"):
        gmap.mark_traversed((0.0, 0.0, 0.0), (0.0, 1.0))
    with pytest.raises(ConfigError, match="constraint"):
        GridMapConfig(constraint="magic")
    with pytest.raises(ConfigError, match="permeable_fraction"):
        GridMapConfig(permeable_fraction=0.0)
    with pytest.raises(ConfigError, match="ray_stride"):
        GridMapConfig(ray_stride=0)


@pytest.mark.parametrize("radius", [0, 1, 2, 5])
def test_permeability_window_equals_box_sums(radius: int) -> None:
    """The kernel's running sums against summed-area-table box sums, NaN counts as 0."""
    from arte.mapping import _kernels
    from arte.mapping.gridmap import box_sum

    rng = np.random.default_rng(radius)
    for shape in ((7, 9), (40, 50), (3, 2)):
        passes = ((rng.random(shape) < 0.1) * 4.0).astype(np.float32)
        count = rng.integers(0, 40, shape).astype(np.float32)
        count[0, 0] = np.nan
        out = np.empty(shape, bool)
        _kernels.permeable(passes, count, radius, 0.05, out)
        bp, bc = box_sum(passes, radius), box_sum(count, radius)
        assert np.array_equal(out, (bp > 0) & (bp >= 0.05 * (bp + bc))), shape


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_pass_evidence_rule_is_the_composed_rule(seed: int) -> None:
    """`constraint_mask`'s one-pass kernel (permeability judged at the tall cells only) against
    the rule composed over the whole map: height rule & ~permeable & confirmed & ~cleared, on a
    scene of blocks and a canopy scanned from several places, with a drive over part of it."""
    from arte.mapping import _kernels
    from arte.mapping.gridmap import constraint_mask, height_rule

    rng = np.random.default_rng(seed)
    cfg = dataclasses.replace(CFG, confirm_min_scans=2, permeable_radius_m=0.15)
    gmap = GridMap(cfg, center_xy=(0.0, 0.0), robot_z=0.0)
    blocks = [
        (float(x), float(x) + 0.4, float(y), float(y) + 0.4, float(t))
        for x, y, t in zip(
            rng.uniform(1, 7, 6), rng.uniform(-3, 3, 6), rng.uniform(0.2, 0.8, 6), strict=True
        )
    ]
    for ox in (-2.0, 0.0, 2.5):
        pts, origin = _scan((ox, float(rng.uniform(-1, 1))), blocks, (3.0, 5.0, -1.0, 1.0), rng)
        gmap.insert(pts, origin=origin)
    gmap.mark_traversed(Pose.from_xyz_rpy(blocks[0][0], blocks[0][2], 0.0), (1.0, 1.0))
    layers = gmap.layers()
    got = constraint_mask(layers, cfg)
    permeable = np.empty(layers.spec.shape, bool)
    _kernels.permeable(
        np.ascontiguousarray(layers.pass_through), np.ascontiguousarray(layers.count),
        cfg.permeable_radius_cells, cfg.permeable_fraction, permeable,
    )  # fmt: skip
    near = layers.near_returns
    confirmed = (near >= cfg.confirm_min_returns) | (layers.scans >= cfg.confirm_min_scans)
    cleared = layers.traversed & (near < cfg.traversed_min_returns)
    tall = height_rule(layers, cfg)
    want = tall & ~permeable & confirmed & ~cleared
    assert np.array_equal(got, want)
    # the scene has lethal cells and tall cells the evidence spares (the canopy's: permeable)
    assert want.any() and (tall & permeable).any()
