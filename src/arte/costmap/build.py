"""Dense inference of C_r over the map (paper Sec. IV-D): the costmap the planner reads.

The costmap has one cell per patch position at a stride of `stride_cells` map cells: cell (i, j)
is the N x N patch whose top-left map cell is (i * s, j * s), so its centre lies N/2 cells further
on. Its cost is the model's expected class scaled to [0, 1], its uncertainty the predictive
entropy over log K; it is lethal where any cell of the patch is in the constraint map (the
paper's "sliced patch higher than the threshold", conservative by half a patch) and unknown where
fewer than `min_known_fraction` of the patch's cells were observed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from arte.core.errors import ConfigError, InputError
from arte.core.types import F32, GridSpec
from arte.costmap.types import Costmap


class DenseModel(Protocol):
    """What the costmap needs of Π_θ: per-patch logits over a whole map.

    `dense(x, stride)` maps (B, 3, H, W) to (B, K, H', W'), output (i, j) being the patch with
    top-left cell (i * stride, j * stride). Models without a stride argument are evaluated at
    stride 1 and subsampled.
    """

    patch_size: int

    def dense(self, x: torch.Tensor, stride: int) -> torch.Tensor: ...


@dataclass(frozen=True, slots=True)
class CostmapConfig:
    """How the costmap is made.

    Attributes:
        stride_cells: map cells between costmap cells (5 = one wheel patch = 0.25 m; 1 = every
            cell, 25 times the work).
        patch_cells: N, the model's patch side in cells.
        min_known_fraction: patches with fewer observed cells are unknown.
    """

    stride_cells: int = 5
    patch_cells: int = 10
    min_known_fraction: float = 0.5

    def __post_init__(self) -> None:
        if self.stride_cells < 1:
            raise ConfigError(f"stride_cells must be >= 1, got {self.stride_cells}")
        if self.patch_cells < 2:
            raise ConfigError(f"patch_cells must be >= 2, got {self.patch_cells}")
        if not 0.0 <= self.min_known_fraction <= 1.0:
            raise ConfigError(
                f"min_known_fraction must be in [0, 1], got {self.min_known_fraction}"
            )


def costmap_spec(spec: GridSpec, config: CostmapConfig) -> GridSpec:
    """Geometry of the costmap of a map with geometry `spec`."""
    s, n = config.stride_cells, config.patch_cells
    h, w = spec.shape
    if h < n or w < n:
        raise InputError(f"map {spec.shape} is smaller than the patch {n}")
    shape = ((h - n) // s + 1, (w - n) // s + 1)
    off = (n / 2 - s / 2) * spec.resolution_m
    return GridSpec(
        spec.resolution_m * s, shape, (spec.origin_xy[0] + off, spec.origin_xy[1] + off)
    )


def _pool_masks(
    known: npt.NDArray[np.bool_], lethal: npt.NDArray[np.bool_], config: CostmapConfig
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    n, s = config.patch_cells, config.stride_cells
    k = torch.from_numpy(known.astype(np.float32))[None, None]
    frac = F.avg_pool2d(k, n, s)[0, 0].numpy()
    le = torch.from_numpy(lethal.astype(np.float32))[None, None]
    lethal_c = F.max_pool2d(le, n, s)[0, 0].numpy() > 0
    return frac < config.min_known_fraction, lethal_c


def _check(cn: np.ndarray, known: np.ndarray, lethal: np.ndarray, spec: GridSpec) -> None:
    h, w = spec.shape
    if cn.shape != (3, h, w) or cn.dtype != np.float32:
        raise InputError(f"cn must be a (3, {h}, {w}) float32 array, got {cn.shape} {cn.dtype}")
    for name, m in (("known", known), ("lethal", lethal)):
        if m.shape != (h, w) or m.dtype != np.bool_:
            raise InputError(f"{name} must be a ({h}, {w}) bool array, got {m.shape} {m.dtype}")


def mean_costmap(
    cn: F32,
    known: npt.NDArray[np.bool_],
    lethal: npt.NDArray[np.bool_],
    spec: GridSpec,
    config: CostmapConfig | None = None,
) -> Costmap:
    """The paper's rule-based Mean: the equal-weight average of the three C_n channels, averaged
    over each patch's observed cells; uncertainty 0 where observed."""
    cfg = config or CostmapConfig()
    _check(cn, known, lethal, spec)
    n, s = cfg.patch_cells, cfg.stride_cells
    c = torch.from_numpy(cn.mean(axis=0) * known)[None, None]
    k = torch.from_numpy(known.astype(np.float32))[None, None]
    num = F.avg_pool2d(c, n, s)[0, 0].numpy()
    den = F.avg_pool2d(k, n, s)[0, 0].numpy()
    cost = np.where(den > 0, num / np.maximum(den, 1e-9), 0.0).astype(np.float32)
    unknown, lethal_c = _pool_masks(known, lethal, cfg)
    unc = unknown.astype(np.float32)
    return Costmap(costmap_spec(spec, cfg), np.clip(cost, 0, 1), unc, lethal_c, unknown)


@torch.no_grad()
def model_costmap(
    model: DenseModel | torch.nn.Module,
    cn: F32,
    known: npt.NDArray[np.bool_],
    lethal: npt.NDArray[np.bool_],
    spec: GridSpec,
    config: CostmapConfig | None = None,
) -> Costmap:
    """The learned costmap: Π_θ over every patch position at the configured stride.

    cost = E[class] / (K - 1) under the model's softmax; uncertainty = entropy / log K.
    """
    cfg = config or CostmapConfig()
    _check(cn, known, lethal, spec)
    if getattr(model, "patch_size", cfg.patch_cells) != cfg.patch_cells:
        raise InputError(
            f"model patch_size {getattr(model, 'patch_size', None)} != config {cfg.patch_cells}"
        )
    x = torch.from_numpy(cn)[None]
    was_training = bool(getattr(model, "training", False))
    if isinstance(model, torch.nn.Module):
        model.eval()
    dense = getattr(model, "dense", None)
    if not callable(dense):
        raise InputError(
            f"the model must have a dense(x[, stride]) method, got {type(model).__name__}"
        )
    try:
        if hasattr(model, "native_stride"):
            logits = dense(x, cfg.stride_cells)
        else:
            logits = dense(x)[:, :, :: cfg.stride_cells, :: cfg.stride_cells]
    finally:
        if isinstance(model, torch.nn.Module) and was_training:
            model.train()
    logp = torch.log_softmax(logits[0].float(), dim=0)
    p = logp.exp()
    k = p.shape[0]
    levels = torch.arange(k, dtype=torch.float32).view(k, 1, 1) / (k - 1)
    cost = (p * levels).sum(0).clamp_(0, 1).numpy()
    ent = (-(p * logp).sum(0) / math.log(k)).clamp_(0, 1).numpy()
    unknown, lethal_c = _pool_masks(known, lethal, cfg)
    cspec = costmap_spec(spec, cfg)
    if cost.shape != cspec.shape:
        raise InputError(f"model gave a {cost.shape} costmap, expected {cspec.shape}")
    ent = np.where(unknown, np.float32(1.0), ent).astype(np.float32)
    return Costmap(cspec, cost.astype(np.float32), ent, lethal_c, unknown)
