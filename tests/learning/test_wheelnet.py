from __future__ import annotations

import pytest
import torch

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


@pytest.mark.parametrize("stride", [5, 2, 1])
def test_the_costmap_s_map_pass_equals_the_torch_embedding(stride: int) -> None:
    """`embed_map` (one numba pass without autograd) gives `embed`'s values on odd-sized
    maps, for every stride; with autograd it is `embed` itself."""
    torch.manual_seed(3)
    model = WheelPatchNet(num_classes=4, width=8, cell_width=6).eval()
    x = torch.rand(1, 3, 23, 31) - 0.2  # some features below zero: the relu matters
    with torch.no_grad():
        fast, ref = model.embed_map(x, stride), model.embed(x, stride)
    assert fast.shape == ref.shape == (1, 12, (23 - 5) // stride + 1, (31 - 5) // stride + 1)
    torch.testing.assert_close(fast, ref, atol=1e-5, rtol=1e-5)
    y = model.embed_map(x, 5)
    assert y.requires_grad  # the training path: torch's, differentiable
