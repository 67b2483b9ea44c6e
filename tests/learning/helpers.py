"""Small models and streams for the learning tests."""

from __future__ import annotations

import torch

from arte.learning import OCLConfig, ReducedResNet18, make_learner

SHAPE = (3, 8, 8)
K = 4


def tiny_model(seed: int = 0) -> torch.nn.Module:
    """Reduced ResNet18 of width 4 on 3×8×8 (with batch norm, so buffers are exercised)."""
    torch.manual_seed(seed)
    return ReducedResNet18(K, in_channels=3, nf=4)


def batches(n: int, seed: int = 0, size: int = 10) -> list[tuple[torch.Tensor, torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    return [
        (torch.rand((size, *SHAPE), generator=g), torch.randint(0, K, (size,), generator=g))
        for _ in range(n)
    ]


def learner(method: str, seed: int = 0, **cfg):
    config = OCLConfig(**{"memory_capacity": 30, "mir_subsample": 20, **cfg})
    return make_learner(method, tiny_model(seed), SHAPE, K, config, seed=seed)


def snapshot(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
