from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.core import ConfigError, InputError
from arte.learning.wheelnet import WheelPatchNet


@pytest.mark.parametrize("wheel", ["pooled", "conv"])
@pytest.mark.parametrize("stride", [5, 1])
def test_dense_equals_forward_on_every_patch(stride: int, wheel: str) -> None:
    torch.manual_seed(1)
    model = WheelPatchNet(num_classes=4, width=8, wheel=wheel).eval()
    x = torch.randn(2, 3, 33, 41)
    with torch.no_grad():
        d = model.dense(x, stride)
        assert d.shape == (2, 4, (33 - 10) // stride + 1, (41 - 10) // stride + 1)
        for i in range(d.shape[2]):
            for j in range(d.shape[3]):
                p = model(x[:, :, i * stride : i * stride + 10, j * stride : j * stride + 10])
                assert torch.allclose(p, d[:, :, i, j], atol=1e-5)


@pytest.mark.parametrize("channels_last", [False, True])
@pytest.mark.parametrize("patch", [10, 6])
def test_the_pooled_forward_is_the_convolutions_in_value_and_gradient(
    patch: int, channels_last: bool
) -> None:
    """`forward`'s matrix products ("pooled") are the module's convolutions: the same logits
    and the same gradient of every parameter, within float rounding, in either memory
    format, with ReLU zeros (ties of the max) among the cells."""
    torch.manual_seed(3)
    model = WheelPatchNet(num_classes=5, patch_size=patch, width=8, cell_width=6)
    x = torch.randn(7, 3, patch, patch)
    x[:3, :, :2, :] = -5.0  # cells whose features are all ReLU zeros: the max's ties
    if channels_last:
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        x = x.contiguous(memory_format=torch.channels_last)

    def reference(m: WheelPatchNet) -> torch.Tensor:
        e = m.embed(x, m.wheel)
        return m.head(torch.relu(m.pair(e))).flatten(1)

    target = torch.randint(0, 5, (7,))
    grads = []
    for fn in (model.forward, lambda _x: reference(model)):
        model.zero_grad()
        logits = fn(x)
        torch.nn.functional.cross_entropy(logits, target).backward()
        grads.append((logits.detach(), [p.grad.clone() for p in model.parameters()]))
    (ours, g_ours), (theirs, g_theirs) = grads
    assert ours.shape == (7, 5)
    assert torch.allclose(ours, theirs, atol=1e-5)
    for a, b in zip(g_ours, g_theirs, strict=True):
        assert torch.allclose(a, b, atol=1e-5)


def test_quadrants_are_seen_separately() -> None:
    """A change inside one wheel patch changes the output; the model reads all four."""
    torch.manual_seed(2)
    model = WheelPatchNet(num_classes=3).eval()
    base = torch.zeros(1, 3, 10, 10)
    with torch.no_grad():
        y0 = model(base)
        for r, c in [(0, 0), (0, 5), (5, 0), (5, 5)]:
            x = base.clone()
            x[:, :, r : r + 5, c : c + 5] = 1.0
            assert not torch.allclose(model(x), y0)


def test_the_pooled_wheel_feels_a_step_wherever_it_lies_in_the_patch() -> None:
    """Max- and mean-pooled cell features: a one-cell step moved within a wheel patch gives
    the same output; the linear "conv" embedding tells the positions apart."""
    torch.manual_seed(4)
    outs = {}
    for wheel in ("pooled", "conv"):
        model = WheelPatchNet(num_classes=3, width=8, wheel=wheel).eval()
        ys = []
        for r, c in [(0, 0), (2, 3), (4, 4)]:
            x = torch.zeros(1, 3, 10, 10)
            x[0, :, r, c] = 1.0
            with torch.no_grad():
                ys.append(model(x))
        outs[wheel] = ys
    assert all(torch.allclose(y, outs["pooled"][0], atol=1e-6) for y in outs["pooled"])
    assert not torch.allclose(outs["conv"][0], outs["conv"][1])


def test_validation() -> None:
    with pytest.raises(ConfigError):
        WheelPatchNet(wheel="mlp")
    with pytest.raises(ConfigError):
        WheelPatchNet(patch_size=9)
    with pytest.raises(InputError, match=r"expected \(B, 3, 10, 10\)"):
        WheelPatchNet()(torch.zeros(1, 3, 8, 8))
    with pytest.raises(InputError, match="smaller than the patch"):
        WheelPatchNet().dense(torch.zeros(1, 3, 8, 8))


def _blanked(seed: int, shape: tuple[int, int], blank: float) -> torch.Tensor:
    """A (1, 3, H, W) map, some features below zero (the relu matters), a `blank` fraction
    of its cells all zero (unobserved: the kernel's shortcut), in blocks and scattered."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, *shape, generator=g) - 0.2
    x[:, :, : shape[0] // 3] = 0.0  # a band of whole blank windows
    x[:, :, torch.rand(shape, generator=g) < blank] = 0.0
    x[0, 1, 5, 7] = 0.0  # a cell with one zero channel only
    return x


@pytest.mark.parametrize("stride", [5, 2, 1])
def test_the_costmap_s_map_pass_equals_the_torch_embedding(stride: int) -> None:
    """`embed_windows` (one numba pass without autograd) gives `embed`'s values on every
    window grid of odd-sized, partly blank maps, for every stride; with autograd it is
    `embed` itself."""
    torch.manual_seed(3)
    model = WheelPatchNet(num_classes=4, width=8, cell_width=6).eval()
    x = _blanked(0, (23, 31), 0.3)
    grids = [(0, 0, (23 - 5) // stride + 1, (31 - 5) // stride + 1), (3, 2, 2, 3), (1, 4, 1, 1)]
    with torch.no_grad():
        fast = model.embed_windows(x, stride, grids)
        for e, (r, c, rows, cols) in zip(fast, grids, strict=True):
            ref = model.embed(x[:, :, r:, c:], stride)[:, :, :rows, :cols]
            assert e.shape == ref.shape == (1, 12, rows, cols)
            torch.testing.assert_close(e, ref, atol=1e-5, rtol=1e-5)
    y = model.embed_windows(x, 5, [(0, 0, 1, 1)])[0]
    assert y.requires_grad  # the training path: torch's, differentiable


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    stride=st.sampled_from([1, 2, 3, 5]),
    blank=st.floats(0.0, 1.0),
    offsets=st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=3),
)
def test_window_grids_together_equal_each_alone_to_the_bit(
    seed: int, stride: int, blank: float, offsets: list[tuple[int, int]]
) -> None:
    """Several grids in one pass (each cell's features once, blank windows folded lazily)
    give each grid's values alone, to the bit, and a window the same bits wherever it sits
    in its grid."""
    torch.manual_seed(seed)
    model = WheelPatchNet(num_classes=3, width=4, cell_width=8).eval()
    x = _blanked(seed, (26, 29), blank)
    grids = [(r, c, (26 - 5 - r) // stride + 1, (29 - 5 - c) // stride + 1) for r, c in offsets]
    with torch.no_grad():
        together = model.embed_windows(x, stride, grids)
        for e, g in zip(together, grids, strict=True):
            assert torch.equal(e, model.embed_windows(x, stride, [g])[0])
        r, c, rows, cols = grids[0]
        last = model.embed_windows(x, stride, [(r + stride * (rows - 1), c, 1, cols)])[0]
        assert torch.equal(together[0][:, :, -1:], last)


def test_window_grids_outside_the_map_are_refused() -> None:
    model = WheelPatchNet().eval()
    with torch.no_grad():
        assert model.embed_windows(torch.zeros(1, 3, 12, 12), 5, []) == []
    with torch.no_grad(), pytest.raises(InputError, match="leaves the map"):
        model.embed_windows(torch.zeros(1, 3, 12, 12), 5, [(0, 0, 2, 3)])
    with pytest.raises(InputError, match=r"expected \(1, 3, H, W\)"):
        model.embed_windows(torch.zeros(2, 3, 12, 12), 5, [(0, 0, 1, 1)])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**16),
    stride=st.sampled_from([1, 2, 3, 5, 7]),
    blank=st.floats(0.0, 1.0),
    offsets=st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=3),
    pad=st.integers(0, 6),
    in_channels=st.sampled_from([3, 1, 4]),
    masked=st.booleans(),
)
def test_the_window_table_holds_the_embeddings_of_the_non_blank_windows(
    seed: int,
    stride: int,
    blank: float,
    offsets: list[tuple[int, int]],
    pad: int,
    in_channels: int,
    masked: bool,
) -> None:
    """`pooled_window_table` (the sparse pass's kernel: only the non-blank cells computed, the
    map's zero padding implicit, a mask's cells left out) against `pooled_windows` on the
    padded (masked) map: the same embeddings within float rounding, blank windows at row 0."""
    import numpy as np

    from arte.learning._wheel_kernels import pooled_window_table, pooled_windows

    torch.manual_seed(seed)
    model = WheelPatchNet(num_classes=3, width=4, cell_width=8, in_channels=in_channels).eval()
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(in_channels, 21, 27, generator=g) - 0.2
    x[:, torch.rand((21, 27), generator=g) < blank] = 0.0
    xp = torch.nn.functional.pad(x, (pad, pad, pad, pad))
    hp, wp = xp.shape[1:]
    grids = np.array(
        [(r, c, (hp - 5 - r) // stride + 1, (wp - 5 - c) // stride + 1) for r, c in offsets],
        np.int64,
    )
    lin = model.cell[0]
    assert isinstance(lin, torch.nn.Conv2d) and lin.bias is not None
    weight = np.ascontiguousarray(lin.weight.detach().numpy()[:, :, 0, 0].T)
    bias = lin.bias.detach().numpy().copy()
    rows, cols = int(grids[:, 2].max()), int(grids[:, 3].max())
    index = np.full((len(grids), rows, cols), -1, np.int32)
    if masked:  # the cells the mask leaves out read zero
        keep = torch.rand((21, 27), generator=g) < 0.8
        xp = torch.nn.functional.pad(x * keep, (pad, pad, pad, pad))
        mask = keep.numpy().view(np.uint8)
    else:
        mask = np.zeros((0, 0), np.uint8)
    dense = np.empty((len(grids), 16, rows, cols), np.float32)
    pooled_windows(xp.numpy().copy(), weight, bias, 5, stride, grids, dense)
    live = np.empty(8, np.int64)
    flat = x.numpy().reshape(in_channels, -1)
    lo, hi = np.minimum(flat.min(axis=1), 0), np.maximum(flat.max(axis=1), 0)
    emb_out = np.full(len(grids) * (rows * cols + 1) * 16, np.nan, np.float32)
    counts, n_live = pooled_window_table(
        x.numpy(), mask, pad, weight, bias, 5, stride, grids, emb_out, index, lo, hi, live
    )
    emb = emb_out[: len(grids) * (rows * cols + 1) * 2 * n_live].reshape(len(grids), -1, 2 * n_live)
    # the features left out are zero on every window; the table holds the others'
    live = live[:n_live]
    dead = np.setdiff1d(np.arange(8), live)
    for p, (_, _, n, m) in enumerate(grids):
        assert (dense[p, dead, :n, :m] == 0).all() and (dense[p, 8 + dead, :n, :m] == 0).all()
    cols_live = np.concatenate([live, 8 + live])
    blank_emb = np.concatenate([np.maximum(bias, 0)] * 2)[cols_live]
    for p, (r0, c0, n, m) in enumerate(grids):
        np.testing.assert_array_equal(emb[p, 0], blank_emb)
        t = index[p, :n, :m]
        assert sorted(t[t > 0].tolist()) == list(range(1, counts[p] + 1))
        for i in range(n):
            for j in range(m):
                win = xp[:, r0 + i * stride : r0 + i * stride + 5, c0 + j * stride :][:, :, :5]
                assert (t[i, j] == 0) == bool((win == 0).all())
                np.testing.assert_allclose(
                    emb[p, t[i, j]], dense[p, cols_live, i, j], rtol=1e-5, atol=1e-6
                )


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**16),
    stride=st.sampled_from([1, 2, 5]),
    blank=st.floats(0.0, 1.0),
    headings=st.integers(1, 3),
)
def test_footprint_logits_are_combine_on_the_embeddings(
    seed: int, stride: int, blank: float, headings: int
) -> None:
    """`footprint_logits` (window table, per-wheel products, a gather, the head as matrix
    products) gives `combine` on `embed_windows`'s embeddings of every cell's four windows,
    for random wheel placements on several grids; the cells it leaves out have four blank
    windows and the last column's logits."""
    import numpy as np

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = WheelPatchNet(num_classes=5, width=8, cell_width=6).eval()
    x = _blanked(seed, (31, 37), blank)
    hc, wc = 3, 4
    grids = [(0, 0, (31 - 5) // stride + 1, (37 - 5) // stride + 1), (1, 2, 5, 6), (3, 0, 4, 4)]
    wheels = []
    for _ in range(headings):
        per = []
        for _ in range(4):
            p = int(rng.integers(len(grids)))
            per.append(
                (
                    p,
                    int(rng.integers(grids[p][2] - hc + 1)),
                    int(rng.integers(grids[p][3] - wc + 1)),
                )
            )
        wheels.append(per)
    with torch.no_grad():
        emb = model.embed_windows(x, stride, grids)
        got = model.footprint_logits(x, 0, stride, grids, wheels, (hc, wc))
        assert got is not None and len(got) == headings
        blank_e = torch.cat([torch.relu(model.cell[0].bias)] * 2)[None, :, None, None]  # type: ignore[index]
        for per, (idx, logits) in zip(wheels, got, strict=True):
            parts = [emb[p][:, :, kr : kr + hc, kc : kc + wc] for p, kr, kc in per]
            want = model.combine(torch.cat(parts, dim=1))[0].reshape(5, -1)
            assert logits.shape == (5, len(idx) + 1)
            torch.testing.assert_close(logits[:, :-1], want[:, idx], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(
                logits[:, -1], model.combine(torch.cat([blank_e] * 4, dim=1))[0, :, 0, 0]
            )
            rest = np.setdiff1d(np.arange(hc * wc), idx.numpy())
            for cell in rest:
                i, j = divmod(int(cell), wc)
                for p, kr, kc in per:
                    r0, c0 = grids[p][0] + (kr + i) * stride, grids[p][1] + (kc + j) * stride
                    assert (x[0, :, r0 : r0 + 5, c0 : c0 + 5] == 0).all()
    assert model.footprint_logits(x, 0, stride, grids, wheels, (hc, wc)) is None  # autograd
    conv = WheelPatchNet(wheel="conv").eval()
    with torch.no_grad():
        assert conv.footprint_logits(x, 0, stride, grids, wheels, (hc, wc)) is None
        with pytest.raises(InputError, match=r"wheels \(headings, 4, 3\)"):
            model.footprint_logits(x, 0, stride, grids, [[(0, 0, 0)] * 3], (hc, wc))
        with pytest.raises(InputError, match="do not fit"):
            model.footprint_logits(x, 0, stride, grids, [[(0, 99, 0)] * 4], (hc, wc))
        with pytest.raises(InputError, match="mask must be"):
            model.footprint_logits(x, 0, stride, grids, wheels, (hc, wc), np.ones((3, 3), bool))
