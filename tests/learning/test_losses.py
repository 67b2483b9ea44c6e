"""The learners' loss: cross-entropy, and its ordinal form for ordered classes (C_r's bins)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from arte.core import ConfigError
from arte.learning.config import OCLConfig, OfflineConfig
from arte.learning.losses import class_loss


def test_sigma_zero_is_plain_cross_entropy() -> None:
    torch.manual_seed(0)
    logits, y = torch.randn(7, 5), torch.randint(0, 5, (7,))
    assert torch.allclose(class_loss(logits, y), F.cross_entropy(logits, y))
    assert torch.allclose(
        class_loss(logits, y, reduction="none"), F.cross_entropy(logits, y, reduction="none")
    )


def test_the_ordinal_loss_charges_a_far_miss_more_than_a_near_one() -> None:
    k = 10
    y = torch.tensor([2])
    near = torch.full((1, k), -5.0)
    near[0, 3] = 5.0  # confident, one class off
    far = torch.full((1, k), -5.0)
    far[0, 9] = 5.0  # confident, seven classes off
    ce_near, ce_far = F.cross_entropy(near, y), F.cross_entropy(far, y)
    assert torch.isclose(ce_near, ce_far)  # the one-hot loss cannot tell them apart
    assert class_loss(near, y, 1.0) < class_loss(far, y, 1.0) - 2.0
    # its minimum is at the Gaussian target itself: the gradient there vanishes
    grid = torch.arange(k, dtype=torch.float32)
    target = torch.softmax(-((grid - 2.0) ** 2) / 2.0, 0)
    logits = target.log()[None].clone().requires_grad_(True)
    class_loss(logits, y, 1.0).backward()
    assert logits.grad is not None and logits.grad.abs().max() < 1e-6


def test_settings_refuse_a_negative_sigma() -> None:
    for cls in (OCLConfig, OfflineConfig):
        with pytest.raises(ConfigError, match="label_sigma"):
            cls(label_sigma=-1.0)
    with pytest.raises(ConfigError):
        class_loss(torch.zeros(2, 3), torch.zeros(2, dtype=torch.long), 1.0, reduction="sum")
