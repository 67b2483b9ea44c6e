"""MIR retrieval (Aljundi et al. 2019; the paper's eq. 1) by a virtual SGD step.

The virtual step never touches the real model: the virtual parameters are new tensors
θ^v = θ - lr·∇θ (∇θ the gradient already accumulated in `param.grad`), and both scoring forward
passes run through `torch.func.functional_call` with *copies* of the model's buffers, so batch
normalisation running statistics (and `num_batches_tracked`) of the real model stay as they
were. The model's train/eval mode is kept: in train mode batch norm normalises the scored
subsample with its own statistics, as Mai et al.'s implementation does. A `WheelPatchNet` of the
"pooled" embedding (no buffers, no mode-dependent layer) is called as the function of its
parameters it is (`pooled_logits`), the same arithmetic without the reparametrisation.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.func import functional_call

from arte.learning.losses import class_loss


def _buffer_copies(model: nn.Module) -> dict[str, torch.Tensor]:
    return {name: b.clone() for name, b in model.named_buffers()}


def virtual_parameters(model: nn.Module, lr: float) -> dict[str, torch.Tensor]:
    """θ^v = θ - lr·grad for every parameter (parameters without a gradient are kept as θ).

    Returns new detached tensors keyed like `model.named_parameters()`.
    """
    out: dict[str, torch.Tensor] = {}
    with torch.no_grad():
        for name, p in model.named_parameters():
            out[name] = p.detach() - lr * p.grad if p.grad is not None else p.detach()
    return out


def mir_scores(
    model: nn.Module, lr: float, x: torch.Tensor, y: torch.Tensor, label_sigma: float = 0.0
) -> torch.Tensor:
    """Interference score c(m_i) = l(Ψ_θv(x_i), y_i) - l(Ψ_θ(x_i), y_i) of each example, l the
    learners' loss (`losses.class_loss` with `label_sigma`).

    Needs the gradient of the incoming batch in `param.grad` (the virtual step follows it).
    `x` `(n, ...)`, `y` `(n,)` int64 -> scores `(n,)` float32. The model is left untouched.
    """
    params = {name: p.detach() for name, p in model.named_parameters()}
    virtual = virtual_parameters(model, lr)
    pure = getattr(model, "pooled_logits", None)
    with torch.inference_mode():
        if callable(pure) and getattr(model, "wheel_embedding", None) == "pooled":
            # a function of the parameters alone (no buffers, no mode): called directly
            pre, post = pure(x, params), pure(x, virtual)
        else:
            pre = functional_call(model, {**params, **_buffer_copies(model)}, (x,))
            post = functional_call(model, {**virtual, **_buffer_copies(model)}, (x,))
        loss_pre = class_loss(pre, y, label_sigma, reduction="none")
        loss_post = class_loss(post, y, label_sigma, reduction="none")
    return loss_post - loss_pre


def mir_select(scores: torch.Tensor, k: int) -> torch.Tensor:
    """Positions of the `k` largest scores, largest first (all of them if fewer than `k`)."""
    k = min(k, int(scores.shape[0]))
    return torch.topk(scores, k, largest=True, sorted=True).indices
