"""The plane-fit channels of C_n: slope from a least-squares plane through a window of the
elevation layer, roughness as the RMS of the elevations about it (GridMapConfig.cn="planefit")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.core.errors import ConfigError
from arte.mapping import GridMap, GridMapConfig, plane_fit
from arte.mapping import _kernels as k
from arte.mapping.synthetic import sample_surface


def _reference(e: np.ndarray, r: int, min_cells: int, res: float) -> tuple[np.ndarray, np.ndarray]:
    """The same fit, one window at a time with numpy's least squares."""
    h, w = e.shape
    slope = np.full((h, w), np.nan)
    rough = np.full((h, w), np.nan)
    for i in range(h):
        for j in range(w):
            if np.isnan(e[i, j]):
                continue
            ii, jj = np.mgrid[max(0, i - r) : min(h, i + r + 1), max(0, j - r) : min(w, j + r + 1)]
            v = e[ii, jj].astype(np.float64)
            ok = ~np.isnan(v)
            n = int(ok.sum())
            if n < max(3, min_cells):
                continue
            a = np.c_[jj[ok], ii[ok], np.ones(n)]
            if np.linalg.matrix_rank(a - a.mean(0)) < 2:
                continue
            coef, *_ = np.linalg.lstsq(a, v[ok], rcond=None)
            resid = v[ok] - a @ coef
            slope[i, j] = math.atan(math.hypot(coef[0], coef[1]) / res)
            rough[i, j] = math.sqrt((resid**2).sum() / (n - 3)) if n > 3 else 0.0
    return slope, rough


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    r=st.integers(1, 4),
    missing=st.floats(0.0, 0.6),
    h=st.integers(1, 23),
    w=st.integers(1, 23),
)
def test_plane_fit_equals_a_least_squares_fit_per_window(
    seed: int, r: int, missing: float, h: int, w: int
) -> None:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    e = (0.02 * xx - 0.03 * yy + rng.normal(0.0, 0.01, (h, w)) + 120.0).astype(np.float32)
    e[rng.uniform(size=(h, w)) < missing] = np.nan
    min_cells = max(3, ((2 * r + 1) ** 2) // 2)
    slope, rough = plane_fit(e, r, min_cells, 0.05, z_ref=120.0)
    want_s, want_r = _reference(e, r, min_cells, 0.05)
    # degenerate windows (nearly collinear cells) may be refused by one and fitted by the other
    both = np.isfinite(slope) & np.isfinite(want_s)
    assert np.array_equal(np.isfinite(slope), np.isfinite(rough))
    assert not (np.isfinite(slope) & np.isnan(e)).any()
    assert (np.isfinite(slope) != np.isfinite(want_s)).sum() <= max(1, both.sum() // 20)
    np.testing.assert_allclose(slope[both], want_s[both], atol=1e-4)
    np.testing.assert_allclose(rough[both], want_r[both], atol=1e-5)


def test_a_tilted_plane_has_its_slope_and_no_roughness() -> None:
    yy, xx = np.mgrid[0:40, 0:40] * 0.05
    e = (np.tan(np.radians(20.0)) * (0.6 * xx + 0.8 * yy)).astype(np.float32)
    slope, rough = plane_fit(e, 2, 13, 0.05)
    assert np.degrees(slope[2:-2, 2:-2]) == pytest.approx(20.0, abs=0.01)
    assert float(np.nanmax(rough)) < 1e-4


def test_roughness_is_the_relief_about_the_plane_not_the_tilt() -> None:
    """A 1 cm checkerboard on a 15 degree slope: the roughness is the relief's RMS."""
    yy, xx = np.mgrid[0:30, 0:30]
    bumps = np.where((xx + yy) % 2 == 0, 0.01, -0.01)
    e = (np.tan(np.radians(15.0)) * xx * 0.05 + bumps).astype(np.float32)
    slope, rough = plane_fit(e, 3, 25, 0.05)
    inner = (slice(3, -3), slice(3, -3))
    # 49 cells, 3 parameters: RMS 0.01 m scaled by sqrt(49 / 46)
    assert rough[inner] == pytest.approx(0.01 * math.sqrt(49 / 46), rel=0.05)
    assert np.degrees(slope[inner]) == pytest.approx(15.0, abs=0.3)


def test_too_few_known_cells_give_no_fit() -> None:
    e = np.full((9, 9), np.nan, np.float32)
    e[4, 3:6] = 1.0  # three cells on a line
    slope, rough = plane_fit(e, 2, 3, 0.05)
    assert np.isnan(slope).all() and np.isnan(rough).all()
    e[3, 4] = 1.0  # now four cells, not collinear; min_cells 5 still refuses
    assert np.isnan(plane_fit(e, 2, 5, 0.05)[0]).all()
    assert np.isfinite(plane_fit(e, 2, 4, 0.05)[0][4, 4])


def test_nature_cost_uses_the_plane_fit_and_the_cell_rule_keeps_the_old_channels() -> None:
    cfg = GridMapConfig(size_m=2.0, resolution_m=0.05, slope_window_m=0.25, roughness_window_m=0.25)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 1, (2, 40_000))
    z = 0.2 * x + 0.02 * np.sin(x * 20) + rng.normal(0, 0.004, x.size)
    pts = np.stack([x, y, z], 1).astype(np.float32)
    plane = GridMap(cfg)
    plane.insert(pts)
    lay = plane.layers()
    cn = plane.nature_cost(lay)
    got = lay.surface_roughness
    # the fit of the map's own elevation layer over the 5 x 5 window (half known at least)
    want_s, want_r = _reference(lay.elevation, 2, 13, 0.05)
    np.testing.assert_allclose(got, want_r, atol=1e-5)
    np.testing.assert_allclose(lay.surface_slope, want_s, atol=1e-4)
    assert np.degrees(np.nanmedian(lay.surface_slope)) == pytest.approx(
        math.degrees(math.atan(0.2)), abs=1.5
    )
    # the relief (2 cm sine), not the 4 mm range noise of the points: the cell std sees noise
    assert 0.004 < float(np.nanmedian(got)) < 0.02
    assert float(np.nanmedian(lay.roughness)) < 0.006
    np.testing.assert_allclose(cn[2], np.clip(np.nan_to_num(got) / cfg.r_max_m, 0, 1), atol=1e-6)
    cell = GridMap(GridMapConfig(size_m=2.0, resolution_m=0.05, cn="cell"))
    cell.insert(pts)
    lay_c = cell.layers()
    assert np.isnan(lay_c.surface_roughness).all()
    np.testing.assert_allclose(
        cell.nature_cost(lay_c)[2], np.clip(np.nan_to_num(lay_c.roughness) / 0.05, 0, 1), atol=1e-6
    )


@pytest.mark.parametrize(
    ("window", "res", "cells"), [(0.25, 0.05, 5), (0.25, 0.1, 3), (0.55, 0.05, 11), (0.01, 0.05, 3)]
)
def test_a_window_is_the_nearest_odd_cell_count(window: float, res: float, cells: int) -> None:
    cfg = GridMapConfig(size_m=2.0, resolution_m=res, slope_window_m=window)
    assert 2 * cfg.plane_fit_radius(window) + 1 == cells


@pytest.mark.parametrize(
    "bad", [{"cn": "pca"}, {"slope_window_m": 0.0}, {"roughness_window_m": math.nan},
            {"plane_min_known": 0.0}, {"plane_min_known": 1.5}, {"roughness_window_m": 50.0}],
)  # fmt: skip
def test_bad_plane_fit_settings_are_refused_by_name(bad: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match=next(iter(bad))):
        GridMapConfig(**bad)  # type: ignore[arg-type]


def _bumpy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 0.1 * np.sin(3 * x) * np.cos(2 * y) + 0.05 * x + 0.02 * np.sin(40 * x * y)


_CONFIGS = {
    "default": GridMapConfig(size_m=2.0),
    # three known cells suffice: sparse and collinear windows are refused or fitted
    "sparse": GridMapConfig(size_m=2.0, plane_min_known=0.01),
    "coarse": GridMapConfig(size_m=3.0, resolution_m=0.1, slope_window_m=0.5),
    "two_windows": GridMapConfig(size_m=2.0, roughness_window_m=0.45),
}


def _assert_same_fit(a, b) -> None:  # type: ignore[no-untyped-def]
    """Equal plane-fit layers within float32 rounding; NaN in the same cells."""
    np.testing.assert_allclose(a.surface_slope, b.surface_slope, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(a.surface_roughness, b.surface_roughness, rtol=1e-4, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    config=st.sampled_from(sorted(_CONFIGS)),
    steps=st.lists(
        st.tuples(
            st.floats(-0.9, 0.9),  # move, metres (some cross the storage seam)
            st.floats(-0.9, 0.9),
            st.integers(0, 2**31 - 1),  # seed of the points inserted after the move
            st.sampled_from(["insert", "insert", "insert", "jump", "clear", "still"]),
        ),
        min_size=1,
        max_size=8,
    ),
)
def test_incremental_plane_fit_equals_the_whole_map_fit(
    config: str, steps: list[tuple[float, float, int, str]]
) -> None:
    """After any sequence of inserts, moves (within the map and beyond it) and clears, the
    plane fit `layers()` redoes around the changed cells equals the fit of the whole map
    (`layers(refresh=True)`, a map restored from the same state, and `plane_fit` of the
    elevation), NaN where it is NaN."""
    cfg = _CONFIGS[config]
    gmap = GridMap(cfg)
    rng = np.random.default_rng(0)
    half = cfg.size_m / 2
    gmap.insert(sample_surface(_bumpy, 2000, (-half, half, -half, half), rng, 0.005))
    gmap.layers()  # the first call fits the whole map; later ones what changed
    cx = cy = 0.0
    for dx, dy, seed, kind in steps:
        rng = np.random.default_rng(seed)
        cx, cy = cx + (10 * dx if kind == "jump" else dx), cy + dy
        gmap.move_to((cx, cy))
        if kind == "clear":
            gmap.clear()
        if kind != "still":
            lo_x, lo_y = rng.uniform(-half, half - 0.4, 2)
            n = int(rng.integers(0, 600))
            patch = (cx + lo_x, cx + lo_x + rng.uniform(0.05, 0.8), cy + lo_y, cy + lo_y + 0.4)
            gmap.insert(sample_surface(_bumpy, n, patch, rng, 0.01))
        inc = gmap.layers()
        twin = GridMap(cfg)
        twin.load_state_dict(gmap.state_dict())
        whole = twin.layers()
        assert np.array_equal(inc.elevation, whole.elevation, equal_nan=True)
        _assert_same_fit(inc, whole)
        slope, _ = plane_fit(
            inc.elevation,
            cfg.plane_fit_radius(cfg.slope_window_m),
            cfg.plane_fit_min_cells(cfg.slope_window_m),
            cfg.resolution_m,
            z_ref=0.0,
        )
        np.testing.assert_allclose(inc.surface_slope, slope, rtol=1e-5, atol=1e-6)
        assert not (np.isfinite(inc.surface_slope) & ~inc.known).any()
    _assert_same_fit(gmap.layers(), gmap.layers(refresh=True))


def test_the_plane_fit_is_redone_only_near_what_changed(monkeypatch: pytest.MonkeyPatch) -> None:
    """One new cell redoes the fits of its (2r+1)² window, not the map's."""
    cfg = GridMapConfig(size_m=2.0)
    gmap = GridMap(cfg)
    rng = np.random.default_rng(1)
    gmap.insert(sample_surface(_bumpy, 20_000, (-1, 1, -1, 1), rng, 0.005))
    gmap.layers()
    gmap.insert(np.array([[0.012, 0.012, 0.3]], np.float32))  # one cell, far off the surface
    fits = []
    update = k.plane_fit_update

    def spy(*args):  # type: ignore[no-untyped-def]
        fits.append(update(*args))
        return fits[-1]

    monkeypatch.setattr(k, "plane_fit_update", spy)
    lay = gmap.layers()
    assert fits == [25]
    _assert_same_fit(lay, gmap.layers(refresh=True))
