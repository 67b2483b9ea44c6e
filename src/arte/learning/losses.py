"""The learners' classification loss, with an ordinal option for ordered classes."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from arte.core.errors import ConfigError


def class_loss(
    logits: torch.Tensor, y: torch.Tensor, sigma: float = 0.0, reduction: str = "mean"
) -> torch.Tensor:
    """The learners' loss on `(B, K)` logits and `(B,)` int64 classes.

    `sigma` 0: cross-entropy against the one-hot class. `sigma` > 0 (ordinal classes, such as
    ARTE's C_r bins): cross-entropy against a discrete Gaussian over the classes, centred on the
    true one with a standard deviation of `sigma` classes. A neighbouring class then costs less
    than a far one, so the expected cost the costmap reads keeps the classes' order (the
    classification loss alone treats a miss by one bin like a miss by nine).
    """
    if sigma <= 0.0:
        return F.cross_entropy(logits, y, reduction=reduction)
    k = logits.shape[1]
    grid = torch.arange(k, dtype=logits.dtype, device=logits.device)
    target = torch.softmax(
        -((grid[None, :] - y[:, None].to(logits.dtype)) ** 2) / (2 * sigma**2), 1
    )
    per = -(target * F.log_softmax(logits, dim=1)).sum(dim=1)
    if reduction == "none":
        return per
    if reduction != "mean":
        raise ConfigError(f"reduction must be 'mean' or 'none', got {reduction!r}")
    return per.mean()


__all__ = ["class_loss"]
