"""The costmap's sparse pass (issue 32's speed: `WheelPatchNet.footprint_logits`, the window
table, the per-wheel products, the head on the cells with an observed footprint) gives the
dense pass of before it (`model_costmap(..., sparse=False)`, kept as the reference): cost and
uncertainty within float rounding, the observed fraction, unknown and lethal to the bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arte.core import GridSpec, InputError, Pose
from arte.core.costmap import Costmap
from arte.costmap import CostmapConfig, model_costmap
from arte.costmap._kernels import readout_columns
from arte.costmap.build import _Layout, _lethal_cells, _observed, _pooled_known, _pooled_lethal
from arte.learning.wheelnet import WheelPatchNet
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield
from arte.supervision.cost import expected_level, median_level, normalised_entropy

TOL = 1e-5
"""The largest |difference| of cost and of uncertainty allowed (float rounding: the sums of
the window pooling and of the 2 x 2 combination run in another order)."""


def _assert_equal(got: Costmap, want: Costmap) -> None:
    assert got.spec == want.spec
    assert np.abs(got.cost - want.cost).max() <= TOL
    assert np.abs(got.uncertainty - want.uncertainty).max() <= TOL
    assert got.observed is not None and want.observed is not None
    assert np.array_equal(got.observed, want.observed)
    assert np.array_equal(got.unknown, want.unknown)
    assert np.array_equal(got.lethal, want.lethal)


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 2**16),
    shape=st.tuples(st.integers(7, 70), st.integers(7, 70)),
    stride=st.sampled_from([1, 2, 3, 5, 7]),
    half=st.sampled_from([3, 5]),
    observed=st.floats(0.0, 1.0),
    headings=st.sampled_from([(0.0,), (math.pi / 2,), (0.0, 0.7, math.pi), (-2.5, 1.0)]),
    lethal=st.sampled_from([0.0, 0.005, 0.05]),
    readout=st.sampled_from(["median", "expected"]),
)
def test_the_sparse_pass_equals_the_dense_pass_of_before(
    seed: int,
    shape: tuple[int, int],
    stride: int,
    half: int,
    observed: float,
    headings: tuple[float, ...],
    lethal: float,
    readout: str,
) -> None:
    """Random maps, strides, patch sizes, observed masks (scattered and in blocks, with known
    cells whose C_n is exactly zero), headings and constraint cells."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    h, w = shape
    if min(h, w) < stride:
        return
    res = 0.05
    cfg = CostmapConfig(
        stride_m=stride * res, patch_m=2 * half * res, headings_rad=headings, readout=readout
    )
    spec = GridSpec(res, (h, w), (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))))
    cn = rng.uniform(-0.2, 1.0, (3, h, w)).astype(np.float32).clip(0, 1)  # some exact zeros
    known = rng.uniform(size=(h, w)) < observed
    r0, c0 = rng.integers(0, h), rng.integers(0, w)
    known[r0 : r0 + h // 3, c0 : c0 + w // 3] = rng.uniform() < 0.5  # a block
    lethal_mask = rng.uniform(size=(h, w)) < lethal
    model = WheelPatchNet(
        num_classes=int(rng.integers(2, 11)), patch_size=2 * half, width=8, cell_width=6
    ).eval()
    with torch.no_grad():  # a wider spread of logits than the initialisation's
        for p in model.parameters():
            p.mul_(2.0)
    got = model_costmap(model, cn, known, lethal_mask, spec, cfg)
    want = model_costmap(model, cn, known, lethal_mask, spec, cfg, sparse=False)
    _assert_equal(got, want)


@pytest.mark.parametrize("observed", [0.0, 1.0])
def test_a_blank_and_a_full_map(observed: float) -> None:
    """Nothing observed (every cell the blank footprint's) and everything observed (no blank
    window)."""
    torch.manual_seed(0)
    spec = GridSpec(0.05, (53, 61), (0.0, 0.0))
    rng = np.random.default_rng(0)
    cn = rng.uniform(0.01, 1, (3, 53, 61)).astype(np.float32)
    known = np.full((53, 61), observed > 0)
    lethal = np.zeros((53, 61), bool)
    model = WheelPatchNet(num_classes=6).eval()
    for cfg in (CostmapConfig(), CostmapConfig(headings_rad=(0.0, 1.2))):
        got = model_costmap(model, cn, known, lethal, spec, cfg)
        _assert_equal(got, model_costmap(model, cn, known, lethal, spec, cfg, sparse=False))
        if observed == 0:
            assert np.ptp(got.cost) == 0.0  # one value: the blank footprint's


def test_on_a_lidar_map() -> None:
    """Real inputs: the C_n, known cells and constraint map of a grid map after LiDAR scans
    of the demo terrain, at the loop's default settings."""
    torch.manual_seed(3)
    terrain = DemoTerrain(0, size_m=30.0)
    gmap = GridMap(GridMapConfig(size_m=12.0))
    rng = np.random.default_rng(1)
    for x in (-1.0, 0.0, 1.0):
        z = float(terrain(np.array([x]), np.array([0.0]))[0]) + 0.6
        gmap.insert(scan_heightfield(terrain, Pose.from_xyz_rpy(x, 0.0, z), LidarModel(), rng))
    lay = gmap.layers()
    cn, known, lethal = gmap.nature_cost(lay), lay.known, gmap.constraint_mask(lay)
    assert 0.05 < known.mean() < 0.95 and cn.std() > 0
    model = WheelPatchNet().eval()
    cfg = CostmapConfig()
    got = model_costmap(model, cn, known, lethal, gmap.spec, cfg)
    _assert_equal(got, model_costmap(model, cn, known, lethal, gmap.spec, cfg, sparse=False))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**16),
    stride=st.sampled_from([1, 2, 5]),
    fraction=st.sampled_from([0.0, 0.001, 0.01, 0.1, 1.0]),
    headings=st.sampled_from([(0.0,), (0.4,), (0.0, 2.0)]),
)
def test_the_observed_fraction_and_the_body_mask_are_the_pooled_ones(
    seed: int, stride: int, fraction: float, headings: tuple[float, ...]
) -> None:
    """From integer window counts and from the marked cells: the pooled values to the bit."""
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(stride, 60, 2))
    lay = _Layout(
        GridSpec(0.05, (h, w), (0.0, 0.0)), CostmapConfig(0.05 * stride, headings_rad=headings)
    )
    mask = rng.uniform(size=(h, w)) < fraction
    assert torch.equal(_observed(lay, mask), _pooled_known(lay, mask))
    assert np.array_equal(_lethal_cells(lay, mask), _pooled_lethal(lay, mask))


def test_the_readout_kernel_is_the_readouts() -> None:
    """`readout_columns` against `median_level`, `expected_level`, `normalised_entropy`,
    with peaked, flat and one-hot distributions, and the fill column."""
    rng = np.random.default_rng(0)
    for k in (2, 5, 10):
        logits = rng.normal(0, rng.choice([0.1, 3.0, 30.0], size=(1, 400)), (k, 400))
        p = torch.softmax(torch.from_numpy(logits.astype(np.float32)), dim=0).numpy()
        idx = rng.permutation(600)[:399]
        z = logits.astype(np.float32)
        for median, lg in ((True, z), (False, z), (True, np.zeros((0, 0), np.float32))):
            cost = np.full(600, -1, np.float32)
            ent = np.full(600, -1, np.float32)
            readout_columns(p, lg, idx, median, cost, ent)
            want = median_level(p, axis=0) if median else expected_level(p, axis=0)
            np.testing.assert_allclose(cost[idx], want[:399], rtol=0, atol=1e-6)
            np.testing.assert_allclose(ent[idx], normalised_entropy(p, axis=0)[:399], atol=1e-6)
            rest = np.setdiff1d(np.arange(600), idx)
            assert (cost[rest] == cost[rest][0]).all()
            np.testing.assert_allclose(cost[rest][0], want[399], atol=1e-6)


def test_a_map_with_a_non_finite_value_takes_the_dense_pass() -> None:
    """The sparse pass's kernel assumes finite inputs: `footprint_logits` declines a map with a
    NaN or an infinity, and the costmap is the dense pass's (here refused alike)."""
    torch.manual_seed(0)
    model = WheelPatchNet().eval()
    spec = GridSpec(0.05, (40, 40), (0.0, 0.0))
    cn = np.random.default_rng(0).uniform(0, 1, (3, 40, 40)).astype(np.float32)
    known = np.ones((40, 40), bool)
    lay = _Layout(spec, CostmapConfig())
    for bad in (np.nan, np.inf):
        cn[1, 5, 5] = bad
        with torch.no_grad():
            got = model.footprint_logits(
                torch.from_numpy(cn)[None], lay.pad, lay.stride, lay.grid_array,
                lay.wheel_array, lay.cspec.shape, known,
            )  # fmt: skip
        assert got is None
        for sparse in (True, False):
            with pytest.raises(InputError, match="must be finite"):
                model_costmap(model, cn, known, np.zeros((40, 40), bool), spec, sparse=sparse)
