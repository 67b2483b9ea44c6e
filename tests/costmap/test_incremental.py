"""The incremental costmap (issue 32) equals a whole recompute, and the sparse dense pass the
dense pass, after any sequence of scans, scrolls and learning steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arte.core import GridSpec
from arte.costmap import CostmapConfig, model_costmap
from arte.costmap.incremental import IncrementalCostmap, weights_version
from arte.learning.wheelnet import WheelPatchNet

RES = 0.05
SIDE = 60  # map cells: 12 x 12 costmap cells at the default stride
WORLD = 200


def _assert_same(got: object, want: object) -> None:
    from arte.core.costmap import Costmap

    assert isinstance(got, Costmap) and isinstance(want, Costmap)
    assert got.spec == want.spec
    for name in ("cost", "uncertainty", "observed"):
        np.testing.assert_allclose(
            getattr(got, name), getattr(want, name), rtol=1e-5, atol=1e-6, err_msg=name
        )
    assert (got.lethal == want.lethal).all() and (got.unknown == want.unknown).all()


def test_the_sparse_pass_equals_the_dense_pass_over_several_headings() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    spec = GridSpec(RES, (97, 113), (1.0, -2.0))
    cn = rng.uniform(0, 1, (3, 97, 113)).astype(np.float32)
    known = np.zeros((97, 113), bool)
    known[20:50, 30:70] = rng.uniform(size=(30, 40)) < 0.7
    lethal = rng.uniform(size=(97, 113)) < 0.01
    for wheel in ("pooled", "conv"):
        model = WheelPatchNet(wheel=wheel).eval()
        for headings in ((0.0,), (0.0, 0.7, math.pi)):
            cfg = CostmapConfig(headings_rad=headings)
            sparse = model_costmap(model, cn, known, lethal, spec, cfg)
            dense = model_costmap(model, cn, known, lethal, spec, cfg, sparse=False)
            _assert_same(sparse, dense)
    # nothing observed: every cell is the blank footprint's
    none = np.zeros_like(known)
    _assert_same(
        model_costmap(model, cn, none, lethal, spec),
        model_costmap(model, cn, none, lethal, spec, sparse=False),
    )


def test_weights_version_moves_with_a_step_and_a_load() -> None:
    model = WheelPatchNet()
    v0 = weights_version(model)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    model(torch.rand(2, 3, 10, 10)).sum().backward()
    opt.step()
    v1 = weights_version(model)
    assert v1 != v0
    model.load_state_dict(WheelPatchNet().state_dict())
    assert weights_version(model) != v1
    assert weights_version(object()) == ()


# one operation of a sequence: ("scan", row, col, rows, cols, lethal?), ("scroll", dr, dc),
# ("learn",), ("headings",)
_scan = st.tuples(
    st.just("scan"),
    st.integers(0, SIDE - 1),
    st.integers(0, SIDE - 1),
    st.integers(1, 12),
    st.integers(1, 12),
    st.booleans(),
)
_scroll = st.tuples(
    st.just("scroll"), st.sampled_from([0, 5, -5, 10, 2, -3]), st.sampled_from([0, 5, -10, 1])
)
_ops = st.lists(
    st.one_of(_scan, _scan, _scroll, st.tuples(st.just("learn")), st.tuples(st.just("same"))),
    min_size=1,
    max_size=12,
)


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(ops=_ops, seed=st.integers(0, 3), wheel=st.sampled_from(["pooled", "conv"]))
def test_the_incremental_costmap_equals_a_whole_recompute(
    ops: list[tuple[object, ...]], seed: int, wheel: str
) -> None:
    """After every operation the incremental costmap is the whole recompute's (the dense pass
    of before issue 32), within float rounding."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = WheelPatchNet(num_classes=5, width=8, wheel=wheel, cell_width=8).eval()
    cfg = CostmapConfig()
    inc = IncrementalCostmap(cfg)
    cn_w = rng.uniform(0, 1, (3, WORLD, WORLD)).astype(np.float32)
    known_w = np.zeros((WORLD, WORLD), bool)
    known_w[60:100, 60:100] = rng.uniform(size=(40, 40)) < 0.5
    lethal_w = np.zeros((WORLD, WORLD), bool)
    r, c = 60, 60
    kinds = set()
    for op in ["same", *ops]:
        name = op[0]
        if name == "scan":
            i, j, n, m, leth = (int(v) for v in op[1:])  # type: ignore[call-overload]
            rr, cc = r + i, c + j
            known_w[rr : rr + n, cc : cc + m] = True
            box = cn_w[:, rr : rr + n, cc : cc + m]
            box[:] = rng.uniform(0, 1, box.shape)
            if leth:
                lethal_w[rr, cc] = not lethal_w[rr, cc]
        elif name == "scroll":
            r = int(np.clip(r + int(op[1]), 0, WORLD - SIDE))  # type: ignore[call-overload]
            c = int(np.clip(c + int(op[2]), 0, WORLD - SIDE))  # type: ignore[call-overload]
        elif name == "learn":  # an optimiser step changes every weight in place
            with torch.no_grad():
                for p in model.parameters():
                    p.add_(torch.randn_like(p) * 0.05)
        spec = GridSpec(RES, (SIDE, SIDE), (c * RES, r * RES))
        cn = np.ascontiguousarray(cn_w[:, r : r + SIDE, c : c + SIDE])
        known = known_w[r : r + SIDE, c : c + SIDE].copy()
        lethal = lethal_w[r : r + SIDE, c : c + SIDE].copy()
        got = inc.update(model, cn, known, lethal, spec)
        kinds.add(inc.last_kind)
        _assert_same(got, model_costmap(model, cn, known, lethal, spec, cfg, sparse=False))
    if any(op[0] == "same" for op in ops):
        assert "partial" in kinds  # nothing changed: nothing recomputed


def test_a_pass_with_nothing_changed_recomputes_nothing() -> None:
    torch.manual_seed(0)
    model = WheelPatchNet().eval()
    rng = np.random.default_rng(0)
    spec = GridSpec(RES, (80, 80), (0.0, 0.0))
    cn = rng.uniform(0, 1, (3, 80, 80)).astype(np.float32)
    known = rng.uniform(size=(80, 80)) < 0.5
    lethal = np.zeros((80, 80), bool)
    inc = IncrementalCostmap(CostmapConfig())
    first = inc.update(model, cn, known, lethal, spec)
    again = inc.update(model, cn, known, lethal, spec)
    assert inc.last_kind == "partial" and inc.cells_recomputed == 0
    _assert_same(again, first)
    with torch.no_grad():
        model.pair.weight.add_(0.1)
    inc.update(model, cn, known, lethal, spec)
    assert inc.last_kind == "full"
    # a scroll off the costmap's lattice recomputes all; one on it only the new edge
    shifted = GridSpec(RES, (80, 80), (2 * RES, 0.0))
    inc.update(model, cn, known, lethal, shifted)
    assert inc.last_kind == "full"


@pytest.mark.parametrize("dc", [5, -5])
def test_a_scroll_on_the_lattice_recomputes_only_near_the_edges(dc: int) -> None:
    torch.manual_seed(0)
    model = WheelPatchNet().eval()
    rng = np.random.default_rng(0)
    cn_w = rng.uniform(0, 1, (3, 80, 300)).astype(np.float32)
    known_w = rng.uniform(size=(80, 300)) < 0.5
    lethal_w = rng.uniform(size=(80, 300)) < 0.01
    inc = IncrementalCostmap(CostmapConfig())
    for c in (60, 60 + dc):
        spec = GridSpec(RES, (80, 160), (c * RES, 0.0))
        cn = np.ascontiguousarray(cn_w[:, :, c : c + 160])
        known, lethal = known_w[:, c : c + 160].copy(), lethal_w[:, c : c + 160].copy()
        got = inc.update(model, cn, known, lethal, spec)
    assert inc.last_kind == "partial" and 0 < inc.cells_recomputed < 16 * 32 // 2
    _assert_same(got, model_costmap(model, cn, known, lethal, spec, sparse=False))
