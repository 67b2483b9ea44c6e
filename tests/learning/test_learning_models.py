from __future__ import annotations

import pytest
import torch

from arte.core.errors import ConfigError, InputError
from arte.learning import ReducedResNet18, RTEModel


def test_rte_dense_equals_patchwise():
    """The output of `dense` at (i, j) is the model applied to the patch starting at (i, j)."""
    torch.manual_seed(0)
    model = RTEModel(num_classes=5, in_channels=3, patch_size=10, width=8)
    m = torch.rand(2, 3, 14, 17)
    dense = model.dense(m)
    assert dense.shape == (2, 5, 5, 8)
    for b in range(2):
        for i in range(5):
            for j in range(8):
                patch = m[b : b + 1, :, i : i + 10, j : j + 10]
                torch.testing.assert_close(dense[b, :, i, j], model(patch)[0], atol=1e-5, rtol=1e-5)


def test_rte_patch_and_map_shapes():
    model = RTEModel(num_classes=4)
    assert model(torch.rand(7, 3, 10, 10)).shape == (7, 4)
    with pytest.raises(InputError):
        model(torch.rand(7, 3, 11, 10))
    with pytest.raises(InputError):
        model.dense(torch.rand(1, 3, 9, 30))
    with pytest.raises(ConfigError):
        RTEModel(num_classes=4, patch_size=5)


def test_reduced_resnet18():
    model = ReducedResNet18(num_classes=10, in_channels=3, nf=20)
    n = sum(p.numel() for p in model.parameters())
    assert 1.0e6 < n < 1.2e6
    model.eval()
    assert model(torch.rand(2, 3, 32, 32)).shape == (2, 10)
    assert ReducedResNet18(10, in_channels=1, nf=4)(torch.rand(3, 1, 28, 28)).shape == (3, 10)
    with pytest.raises(InputError):
        model(torch.rand(2, 1, 32, 32))
