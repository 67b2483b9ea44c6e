from __future__ import annotations

import pytest
import torch

from arte.core import ConfigError, InputError
from arte.learning.wheelnet import WheelPatchNet


@pytest.mark.parametrize("stride", [5, 1])
def test_dense_equals_forward_on_every_patch(stride: int) -> None:
    torch.manual_seed(1)
    model = WheelPatchNet(num_classes=4, width=8).eval()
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


def test_validation() -> None:
    with pytest.raises(ConfigError):
        WheelPatchNet(patch_size=9)
    with pytest.raises(InputError, match=r"expected \(B, 3, 10, 10\)"):
        WheelPatchNet()(torch.zeros(1, 3, 8, 8))
    with pytest.raises(InputError, match="smaller than the patch"):
        WheelPatchNet().dense(torch.zeros(1, 3, 8, 8))
