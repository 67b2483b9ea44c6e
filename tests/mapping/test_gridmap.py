from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from arte.core import ConfigError, InputError, PointCloud, Pose
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import LidarModel, plane, sample_surface, scan_heightfield, step

SMALL = GridMapConfig(size_m=6.0, resolution_m=0.05)


def _fill(cfg: GridMapConfig, height, rng, n_per_cell: int = 8) -> GridMap:  # type: ignore[no-untyped-def]
    """A map with `n_per_cell` points at random places inside every cell (stratified)."""
    gmap = GridMap(cfg)
    cx, cy = gmap.spec.cell_centers()
    res = cfg.resolution_m
    for _ in range(n_per_cell):
        x = cx + rng.uniform(-0.499, 0.499, cx.shape) * res
        y = cy + rng.uniform(-0.499, 0.499, cy.shape) * res
        pts = np.stack([x, y, height(x, y)], -1).reshape(-1, 3)
        gmap.insert(pts.astype(np.float32))
    return gmap


def test_flat_plane_has_zero_slope_everywhere_observed(rng: np.random.Generator) -> None:
    gmap = _fill(SMALL, plane(0.0, z0=0.3), rng)
    lay = gmap.layers()
    assert lay.known.all()
    slope = np.degrees(lay.slope)
    assert np.isfinite(slope).all()
    assert np.nanmax(slope) < 0.01
    assert np.allclose(lay.elevation, 0.3, atol=1e-5)
    assert np.nanmax(lay.roughness) < 1e-4
    assert not gmap.constraint_mask().any()


@pytest.mark.parametrize("azimuth_deg", [0.0, 37.0, 90.0, 200.0])
def test_tilted_plane_slope_is_20_degrees(rng: np.random.Generator, azimuth_deg: float) -> None:
    gmap = _fill(SMALL, plane(math.radians(20.0), math.radians(azimuth_deg)), rng)
    slope = np.degrees(gmap.layers().slope)
    assert np.isfinite(slope).all()
    assert np.abs(slope - 20.0).max() < 0.5


def test_tilted_plane_seen_by_a_lidar(rng: np.random.Generator) -> None:
    """Real scan geometry (rings, sparse far cells): every fitted slope is 20 +- 0.5 degrees."""
    surf = plane(math.radians(20.0), math.radians(30.0))
    gmap = GridMap(GridMapConfig(size_m=12.0))
    lidar = LidarModel(range_noise_m=0.0, columns=512)
    for x in (-1.0, 0.0, 1.0):
        z = float(surf(np.array([x]), np.array([0.0]))[0])
        gmap.insert(scan_heightfield(surf, Pose.from_xyz_rpy(x, 0.0, z + 0.7), lidar, rng))
    slope = np.degrees(gmap.layers().slope)
    fitted = np.isfinite(slope)
    assert fitted.sum() > 2000
    assert np.abs(slope[fitted] - 20.0).max() < 0.5


def test_roughness_is_the_std_of_z_per_cell() -> None:
    """Each cell gets z = c +- s_ij (equal counts): its std is exactly s_ij (the cell rule's
    roughness channel)."""
    cfg = GridMapConfig(size_m=1.0, resolution_m=0.1, cn="cell")
    gmap = GridMap(cfg)
    spec = gmap.spec
    s = np.arange(100, dtype=np.float64).reshape(10, 10) * 0.001
    cx, cy = spec.cell_centers()
    pts = []
    for sign in (-1.0, 1.0):
        for off in (-0.02, 0.02):
            pts.append(np.stack([cx + off, cy - off, 0.5 + sign * s], -1).reshape(-1, 3))
    gmap.insert(np.concatenate(pts).astype(np.float32))
    lay = gmap.layers()
    assert np.allclose(lay.roughness, s, atol=2e-6)
    assert np.all(lay.count == 4)
    cn = gmap.nature_cost()
    assert np.allclose(cn[2], np.clip(s / cfg.r_max_m, 0, 1), atol=1e-4)


def test_step_is_marked_lethal_in_the_constraint_map(rng: np.random.Generator) -> None:
    cfg = GridMapConfig(size_m=6.0)
    gmap = _fill(cfg, step(0.4, x_step=0.0), rng)
    lay = gmap.layers()
    lethal = gmap.constraint_mask(lay)
    gx, _ = lay.spec.cell_centers()
    # Upper side within the ground window of the edge: lethal (but the edge column, whose 3 x 3
    # normal spans the face and reads as a near-vertical surface); far from the edge: not.
    res = cfg.resolution_m
    near_top = (gx > res) & (gx < cfg.ground_radius_m - 0.05)
    assert lethal[near_top].all()
    far = np.abs(gx) > cfg.ground_radius_m + 0.1
    assert not lethal[far].any()
    assert not lethal[gx < 0].any()
    cn = gmap.nature_cost(lay)
    assert cn[0][near_top].min() == pytest.approx(1.0)
    assert np.nanmax(np.degrees(lay.slope)[far]) < 0.01


def test_nature_cost_range_and_known_mask(rng: np.random.Generator) -> None:
    gmap = GridMap(SMALL)
    gmap.insert(sample_surface(plane(0.5), 3000, (-1, 1, -1, 1), rng, 0.05))
    cn = gmap.nature_cost()
    lay = gmap.layers()
    assert cn.shape == (3, SMALL.cells, SMALL.cells) and cn.dtype == np.float32
    assert np.isfinite(cn).all() and cn.min() >= 0 and cn.max() <= 1
    assert (cn[:, ~lay.known] == 0).all()
    assert 0 < lay.known.mean() < 0.5


@pytest.mark.parametrize(
    "moves",
    [
        [(0.3, 0.0), (0.6, 0.0)],
        [(-0.45, 0.0), (-0.45, -0.5)],
        [(0.25, 0.35), (-0.3, 0.4), (0.0, -0.6)],
        [(1.0, -1.0), (-1.02, 1.07)],
    ],
)
def test_rolling_keeps_world_values(
    rng: np.random.Generator, moves: list[tuple[float, float]]
) -> None:
    """After moves in any direction, a world point maps to the same layer values as in a map
    built fresh at the final position from the same points."""
    cfg = GridMapConfig(size_m=4.0)
    surf = plane(math.radians(10.0), 0.3)
    core = (-0.7, 0.7, -0.7, 0.7)  # stays inside every footprint below
    first = sample_surface(surf, 20000, core, rng, 0.01)
    later = sample_surface(surf, 20000, core, rng, 0.01)
    rolling = GridMap(cfg)
    rolling.insert(first)
    for xy in moves:
        rolling.move_to(xy)
    rolling.insert(later)
    fresh = GridMap(cfg, center_xy=moves[-1])
    assert fresh.spec == rolling.spec
    fresh.insert(first)
    fresh.insert(later)
    a, b = rolling.layers(), fresh.layers()
    probe = rng.uniform(-0.6, 0.6, (500, 2))
    rc = a.spec.world_to_index(probe)
    for name in ("elevation", "roughness", "count", "max_height", "slope", "height"):
        va = a[name][rc[:, 0], rc[:, 1]]
        vb = b[name][rc[:, 0], rc[:, 1]]
        assert np.allclose(va, vb, atol=1e-5, equal_nan=True), name
    assert np.array_equal(a.known, b.known)


@settings(max_examples=25, deadline=None)
@given(
    steps=st.lists(
        st.tuples(
            st.floats(-0.9, 0.9),  # move, metres (the map is 2 m: some cross the storage seam)
            st.floats(-0.9, 0.9),
            st.integers(0, 2**31 - 1),  # seed of the points inserted after the move
        ),
        min_size=1,
        max_size=6,
    )
)
def test_incremental_layers_equal_a_full_recompute(steps: list[tuple[float, float, int]]) -> None:
    """The layers a map brings up to date cell by cell after each insert and move are those a
    whole-map recompute of the same moments gives (slopes to float32 rounding)."""
    cfg = GridMapConfig(size_m=2.0)
    gmap = GridMap(cfg)
    bumpy = lambda x, y: 0.1 * np.sin(3 * x) * np.cos(2 * y) + 0.05 * x  # noqa: E731
    gmap.insert(sample_surface(bumpy, 3000, (-1, 1, -1, 1), np.random.default_rng(0), 0.01))
    gmap.layers()  # the first call computes the whole map; later ones only what changed
    cx = cy = 0.0
    for dx, dy, seed in steps:
        cx, cy = cx + dx, cy + dy
        gmap.move_to((cx, cy))
        rng = np.random.default_rng(seed)
        lo_x, lo_y = rng.uniform(-1, 0.5, 2)
        patch = (cx + lo_x, cx + lo_x + 0.5, cy + lo_y, cy + lo_y + 0.5)
        gmap.insert(
            sample_surface(bumpy, int(rng.integers(0, 400)), patch, rng, 0.01),
            origin=(cx + rng.uniform(-0.5, 0.5), cy, 0.5),  # rays: the constraint evidence
        )
        if seed % 3 == 0:
            gmap.mark_traversed((cx, cy, float(rng.uniform(-3, 3))), (0.6, 0.4))
        inc = gmap.layers()
        ref = GridMap(cfg)
        ref.load_state_dict(gmap.state_dict())
        full = ref.layers()
        assert inc.spec == full.spec
        assert np.array_equal(inc.known, full.known)
        for name in ("elevation", "roughness", "count", "max_height", "height"):
            assert np.array_equal(inc[name], full[name], equal_nan=True), name
        assert np.allclose(inc.slope, full.slope, atol=1e-5, rtol=0, equal_nan=True)
        for name in ("pass_through", "near_returns", "scans", "traversed"):
            assert np.array_equal(inc[name], full[name]), name
        _assert_same_constraint(gmap, inc, ref, full)


def _assert_incremental_is_whole(gmap: GridMap) -> None:
    inc = gmap.layers()
    ref = GridMap(gmap.config)
    ref.load_state_dict(gmap.state_dict())
    full = ref.layers()
    for name in ("elevation", "roughness", "count", "max_height", "height"):
        assert np.array_equal(inc[name], full[name], equal_nan=True), name
    assert np.array_equal(np.isnan(inc.slope), np.isnan(full.slope)), "slope defined in one only"
    assert np.allclose(inc.slope, full.slope, atol=1e-5, rtol=0, equal_nan=True)
    assert np.array_equal(gmap.nature_cost(inc), ref.nature_cost(full))
    _assert_same_constraint(gmap, inc, ref, full)


def _assert_same_constraint(gmap, inc, ref, full) -> None:  # type: ignore[no-untyped-def]
    """Equal lethal masks, but where a slope lies within float32 rounding of the solid test's
    threshold (the two slopes agree to 1e-5 rad, not bit for bit)."""
    differ = gmap.constraint_mask(inc) != ref.constraint_mask(full)
    edge = np.abs(inc.slope - gmap.config.solid_max_slope_rad) < 1e-4
    assert not (differ & ~edge).any()


_cloud = st.tuples(
    st.integers(0, 2**31 - 1),  # seed
    st.integers(1, 60),  # points
    st.sampled_from(["noisy", "one_cell", "line", "repeat", "duplicates"]),
    st.floats(-0.9, 0.9),  # move before it, metres
)


@given(clouds=st.lists(_cloud, min_size=1, max_size=6))
@settings(max_examples=150, deadline=None)
def test_incremental_equals_whole_map_on_degenerate_clouds(
    clouds: list[tuple[int, int, str, float]],
) -> None:
    """Repeated scans, duplicate points, single-cell clouds, points on a line, noisy clouds:
    after every insert the incremental layers equal a whole-map recompute."""
    gmap = GridMap(GridMapConfig(size_m=2.0))
    gmap.layers()
    last = np.zeros((1, 3), np.float32)
    cx = 0.0
    for seed, n, kind, move in clouds:
        rng = np.random.default_rng(seed)
        cx += move
        gmap.move_to((cx, 0.0))
        if kind == "repeat":
            pts = last
        elif kind == "one_cell":
            pts = np.column_stack(
                [np.full(n, cx + 0.012), np.full(n, 0.012), rng.normal(0, 0.02, n)]
            )
        elif kind == "line":
            t = rng.uniform(-0.2, 0.2, n)
            pts = np.column_stack([cx + t, 0.5 * t, 0.1 * t])
        elif kind == "duplicates":
            base = rng.normal(0, 0.1, (max(1, n // 10), 3)) + np.array([cx, 0.0, 0.0])
            pts = np.repeat(base, 10, axis=0)
        else:
            s = rng.uniform(0.01, 0.5, 3)
            pts = rng.normal(0, 1, (n, 3)) * s + np.array([cx, 0.0, 0.0])
        last = pts.astype(np.float32)
        gmap.insert(last)
        _assert_incremental_is_whole(gmap)


def test_the_same_30_points_twice_define_what_a_recompute_does() -> None:
    """Regression: the incremental slope was 90 degrees (C_n 1) where the recompute gave NaN
    (Newton's step left [0, 1/3] on a degenerate covariance)."""
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, 30), rng.uniform(-0.1, 0.1, 30),
                           rng.uniform(0, 0.05, 30)]).astype(np.float32)  # fmt: skip
    gmap = GridMap(GridMapConfig(size_m=2.0))
    gmap.layers()
    gmap.insert(pts)
    gmap.layers()
    gmap.insert(pts)
    _assert_incremental_is_whole(gmap)


def test_two_points_repeated_are_a_line_not_a_plane() -> None:
    """Regression: 2 distinct points, each twice, in one neighbourhood: collinear, so no slope
    (it read 90 degrees, or a spurious 0, after an incremental update)."""
    a = np.array([[0.0317, 0.1616, -0.0044], [0.0163, 0.2089, 0.0384]], np.float32)
    gmap = GridMap(GridMapConfig(size_m=2.0))
    gmap.layers()
    gmap.insert(a)
    gmap.layers()
    gmap.insert(a)
    lay = gmap.layers()
    assert np.isnan(lay.slope[lay.known]).all()
    _assert_incremental_is_whole(gmap)


def test_rolling_forgets_what_leaves_the_map(rng: np.random.Generator) -> None:
    cfg = GridMapConfig(size_m=2.0)
    gmap = GridMap(cfg)
    gmap.insert(sample_surface(plane(0.0), 5000, (-0.9, -0.5, -0.9, 0.9), rng))
    assert gmap.layers().known.sum() > 0
    gmap.move_to((1.2, 0.0))  # the strip x < 0.2 leaves
    assert gmap.layers().known.sum() == 0
    gmap.move_to((-1.2, 0.0))  # coming back does not resurrect it
    assert gmap.layers().known.sum() == 0
    gmap.move_to((50.0, 50.0))  # a jump larger than the map clears it all
    assert gmap.spec.center_xy == pytest.approx((50.0, 50.0), abs=0.05)


# -- bad input ------------------------------------------------------------------------------


def test_nonfinite_points_are_dropped_counted_and_do_not_poison(rng: np.random.Generator) -> None:
    good = sample_surface(plane(0.2), 4000, (-1, 1, -1, 1), rng, 0.01)
    bad = good[:300].copy()
    bad[:100, 0] = np.nan
    bad[100:200, 1] = np.inf
    bad[200:, 2] = -np.inf
    clean = GridMap(SMALL)
    clean.insert(good)
    dirty = GridMap(SMALL)
    dirty.insert(np.concatenate([bad, good]))
    assert dirty.stats.nonfinite == 300
    assert dirty.stats.inserted == len(good)
    a, b = clean.layers(), dirty.layers()
    for name in ("elevation", "slope", "roughness", "count", "height"):
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_outside_and_implausible_points_are_dropped_and_counted() -> None:
    gmap = GridMap(SMALL, robot_z=1.0)
    pts = np.array(
        [
            [0.0, 0.0, 1.0],  # kept
            [100.0, 0.0, 1.0],  # outside
            [0.0, -3.5, 1.0],  # outside (map is 6 m)
            [0.0, 0.0, 1.0 + SMALL.z_above_robot_m + 0.1],  # too high
            [0.0, 0.0, 1.0 - SMALL.z_below_robot_m - 0.1],  # too low
            [0.0, 0.0, 1e30],  # absurd
        ],
        np.float32,
    )
    assert gmap.insert(pts) == 1
    s = gmap.stats
    assert (s.inserted, s.outside, s.out_of_band, s.nonfinite) == (1, 2, 3, 0)
    assert s.dropped == 5 and s.received == 6
    # The band follows the robot: at robot z = 10 the first point is now too low.
    assert gmap.insert(pts[:1], robot_z=10.0) == 0
    gmap.move_to((0.0, 0.0, 1.0))
    assert gmap.insert(pts[:1]) == 1


def test_empty_cloud_is_counted() -> None:
    gmap = GridMap(SMALL)
    assert gmap.insert(np.zeros((0, 3), np.float32)) == 0
    assert gmap.insert(PointCloud(np.zeros((0, 3), np.float32))) == 0
    assert gmap.stats.empty_clouds == 2 and gmap.stats.clouds == 2
    assert not gmap.layers().known.any()


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (np.zeros((5, 3), np.float64), "dtype float32, got float64"),
        (np.zeros((5, 2), np.float32), r"shape \(N, 3\), got \(5, 2\)"),
        (np.zeros(9, np.float32), r"shape \(N, 3\), got \(9,\)"),
        ([[0.0, 0.0, 0.0]], "got list"),
        (PointCloud(np.zeros((2, 3), np.float32), frame="lidar"), "frame 'lidar'"),
    ],
)
def test_wrong_shape_or_dtype_raises_input_error(value: object, match: str) -> None:
    gmap = GridMap(SMALL)
    with pytest.raises(InputError, match=match):
        gmap.insert(value)  # type: ignore[arg-type]
    assert gmap.stats.received == 0


def test_move_to_rejects_nonfinite() -> None:
    gmap = GridMap(SMALL)
    with pytest.raises(InputError, match="finite"):
        gmap.move_to((math.nan, 0.0))


@settings(max_examples=60, deadline=None)
@given(
    arrays(
        np.float32,
        st.tuples(st.integers(0, 200), st.just(3)),
        elements=st.floats(width=32, allow_nan=True, allow_infinity=True),
    )
)
def test_any_cloud_is_accounted_for_and_layers_stay_sane(pts: np.ndarray) -> None:
    gmap = GridMap(GridMapConfig(size_m=2.0, resolution_m=0.1))
    gmap.insert(pts)
    s = gmap.stats
    assert s.inserted + s.dropped == s.received == len(pts)
    lay = gmap.layers()
    assert int(lay.count.sum()) == s.inserted
    cn = gmap.nature_cost(lay)
    assert np.isfinite(cn).all() and cn.min() >= 0.0 and cn.max() <= 1.0
    assert np.all(np.isfinite(lay.elevation[lay.known]))
    assert np.all(lay.roughness[lay.known] >= 0)


def _canopy_and_box(rng: np.random.Generator, cfg: GridMapConfig) -> tuple[GridMap, np.ndarray]:
    """Flat ground at z 0; over x in [-1.2, -0.6] a 0.7 m canopy (returns scattered through its
    height, some from the ground beneath), over x in [0.6, 1.2] a solid 0.5 m box (returns on its
    top only). Both are narrower than the local-ground window, so both read as tall."""
    gmap = GridMap(cfg)
    n = 60_000
    x = rng.uniform(-2.0, 2.0, n)
    y = rng.uniform(-2.0, 2.0, n)
    keep = ~((x > 0.6) & (x < 1.2) & (np.abs(y) < 1.0))
    gmap.insert(np.stack([x[keep], y[keep], np.zeros(keep.sum())], -1).astype(np.float32))
    m = 20_000
    x = rng.uniform(-1.2, -0.6, m)
    y = rng.uniform(-1.0, 1.0, m)
    z = rng.uniform(0.3, 0.7, m)
    gmap.insert(np.stack([x, y, z], -1).astype(np.float32))
    x = rng.uniform(0.6, 1.2, m)
    y = rng.uniform(-1.0, 1.0, m)
    z = 0.5 + rng.normal(0.0, 0.005, m)
    gmap.insert(np.stack([x, y, z], -1).astype(np.float32))
    return gmap, gmap.spec.cell_centers()[0]


def test_canopy_is_not_lethal_a_solid_box_is(rng: np.random.Generator) -> None:
    cfg = GridMapConfig(size_m=4.0)
    gmap, gx = _canopy_and_box(rng, cfg)
    lay = gmap.layers()
    lethal = gmap.constraint_mask(lay)
    inner = np.abs(gmap.spec.cell_centers()[1]) < 0.9
    canopy = (gx > -1.15) & (gx < -0.65) & inner
    box = (gx > 0.65) & (gx < 1.15) & inner
    # the canopy stands as tall as the box in the height layer ...
    assert np.nanmedian(lay.height[canopy]) > cfg.lethal_height_m
    # ... but only the box is lethal
    assert not lethal[canopy].any()
    assert lethal[box].mean() > 0.9


def test_height_only_rule_is_the_papers(rng: np.random.Generator) -> None:
    cfg = GridMapConfig(
        size_m=4.0, solid_max_roughness_m=math.inf, solid_max_slope_rad=math.inf,
        solid_min_points=1, constraint="height",
    )  # fmt: skip
    gmap, gx = _canopy_and_box(rng, cfg)
    lay = gmap.layers()
    lethal = gmap.constraint_mask(lay)
    tall = lay.known & (lay.height > cfg.lethal_height_m)
    assert np.array_equal(lethal, tall)
    inner = np.abs(gmap.spec.cell_centers()[1]) < 0.9
    assert lethal[(gx > -1.15) & (gx < -0.65) & inner].mean() > 0.9


def test_a_tall_cell_with_too_few_returns_is_not_judged_solid_yet() -> None:
    """One return on a far shrub reads as roughness 0: lethal only once `solid_min_points`
    returns show its spread (or its solid surface). The height rule alone: the evidence rule
    asks for confirmation on top (tests/mapping/test_constraint_evidence.py)."""
    cfg = GridMapConfig(size_m=4.0, constraint="height")
    xs, ys = np.meshgrid(np.arange(-1.9, 1.9, 0.02), np.arange(-1.9, 1.9, 0.02))
    ground = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], -1)
    ground = ground[np.hypot(ground[:, 0] - 1.5, ground[:, 1] - 1.5) > 0.2]  # unseen around it
    far_return = np.array([[1.5, 1.5, 0.6]])  # a single return 0.6 m up
    for min_points, expect in ((3, False), (1, True)):
        gmap = GridMap(dataclasses.replace(cfg, solid_min_points=min_points))
        gmap.insert(np.concatenate([ground, far_return]).astype(np.float32))
        lay = gmap.layers()
        r, c = (int(v) for v in gmap.spec.world_to_index(np.array([[1.5, 1.5]]))[0])
        assert lay.count[r, c] >= 1 and lay.height[r, c] > cfg.lethal_height_m
        assert bool(gmap.constraint_mask(lay)[r, c]) is expect, min_points
    with pytest.raises(ConfigError, match="solid_min_points"):
        GridMapConfig(solid_min_points=0)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_solid_thresholds_are_validated(bad: float) -> None:
    with pytest.raises(ConfigError, match="solid_max_roughness_m"):
        GridMapConfig(solid_max_roughness_m=bad)
    with pytest.raises(ConfigError, match="solid_max_slope_rad"):
        GridMapConfig(solid_max_slope_rad=bad)


def _kernel_insert(gmap: GridMap, pts: np.ndarray) -> None:
    """`insert_points` alone on `gmap`'s storage: the moments and the returns' evidence of
    one scan (id 7, sensor at (0.3, -0.2, 0.5)), no rays."""
    from arte.mapping import _kernels as k

    s = gmap.spec
    k.insert_points(
        pts, s.origin_xy[0], s.origin_xy[1], s.resolution_m, gmap._z_ref, -0.5, 1.0,
        gmap._r0, gmap._c0, gmap._acc, gmap._zmax, gmap._dirty, gmap._counts,
        True, np.array([0.3, -0.2, 0.5]), True, 1.5, 7, gmap._ev, gmap._last,
        np.zeros(0, np.int32),
    )  # fmt: skip


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shift=st.tuples(st.floats(-3, 3), st.floats(-3, 3)))
def test_a_large_cloud_is_inserted_as_its_points_one_by_one(
    seed: int, shift: tuple[float, float]
) -> None:
    """The banded insert of a large cloud (`BUCKET_MIN_POINTS` or more, in random order, on a
    rolled map, with dropped points of every kind) gives the same moments, maxima, dirty flags,
    returns' evidence and counts, to the bit, as the same points inserted in order in small
    pieces."""
    from arte.mapping import _kernels as k

    rng = np.random.default_rng(seed)
    cfg = GridMapConfig(size_m=4.0, resolution_m=0.05)
    n = k.BUCKET_MIN_POINTS + int(rng.integers(0, 5000))
    pts = rng.uniform(-2.5, 2.5, (n, 3)).astype(np.float32)
    pts[:, 2] = rng.normal(0.2, 0.5, n)  # some beyond [-0.5, 1.0]
    pts[rng.integers(0, n, 50), int(rng.integers(0, 3))] = np.nan
    maps = [GridMap(cfg), GridMap(cfg)]
    for g in maps:
        g.move_to(shift)
    _kernel_insert(maps[0], pts)
    for i in range(0, n, 1000):
        _kernel_insert(maps[1], pts[i : i + 1000])
    a, b = maps
    assert a._counts.tolist() == b._counts.tolist()
    assert int(a._counts[k.STAT_NONFINITE]) > 0 and int(a._counts[k.STAT_OUTSIDE]) > 0
    assert int(a._counts[k.STAT_OUT_OF_BAND]) > 0
    assert np.array_equal(a._acc, b._acc)
    assert np.array_equal(a._zmax, b._zmax)
    assert np.array_equal(a._dirty, b._dirty)
    assert np.array_equal(a._ev, b._ev) and np.array_equal(a._last, b._last)
    assert 0 < a._ev[1].sum() < a._counts[k.STAT_INSERTED]  # some returns are far


@pytest.mark.parametrize("shape", [(40, 50), (7, 3), (1, 1), (3, 33)])
@pytest.mark.parametrize("radius", [0, 1, 3, 10])
def test_height_above_ground_is_the_windowed_minimum(shape: tuple[int, int], radius: int) -> None:
    """The separable erosion (`height_above_ground`) against the brute-force minimum over each
    cell's (2r + 1)^2 window of the known cells, clipped at the edges; unknown cells stay NaN."""
    from arte.mapping.gridmap import height_above_ground

    rng = np.random.default_rng(radius * 100 + shape[0])
    e = rng.normal(0.0, 0.3, shape).astype(np.float32)
    e[rng.random(shape) < 0.5] = np.nan
    got = height_above_ground(e, radius)
    h, w = shape
    for i in range(h):
        for j in range(w):
            win = e[max(i - radius, 0) : i + radius + 1, max(j - radius, 0) : j + radius + 1]
            if np.isnan(e[i, j]):
                assert np.isnan(got[i, j])
            else:
                assert got[i, j] == e[i, j] - np.nanmin(win)
