"""Models: the RTE model Π_θ (fully convolutional patch classifier) and Reduced ResNet18.

Both map float32 images `(B, C, H, W)` to class logits `(B, K)`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from arte.core.errors import ConfigError, InputError


class RTEModel(nn.Module):
    """Π_θ: an N×N×C patch of nature cost (N = 10, C = 3: height, slope, roughness) -> K logits.

    Fully convolutional, no padding, no normalisation layer and no pooling across positions, so
    the contract between a patch and a whole map is exact:

    * `forward(x)`: `x` of shape `(B, C, N, N)` -> logits `(B, K)`.
    * `dense(m)`: a map `m` of shape `(B, C, H, W)` (H, W >= N) -> logits `(B, K, H - N + 1,
      W - N + 1)`, and `dense(m)[b, :, i, j] == forward(m[b:b+1, :, i:i+N, j:j+N])[0]` (up to
      float rounding) for every valid (i, j): the output at (i, j) is the model applied to the
      N×N patch whose top-left corner is (i, j). Receptive field N, stride 1. In grid terms the
      output (i, j) belongs to the patch centre (i + (N - 1) / 2, j + (N - 1) / 2) of the input.

    The stack: 3×3, 3×3, 3×3 (valid) convolutions and one (N - 6)×(N - 6) convolution reduce an
    N×N patch to 1×1 (receptive field 3 + 2 + 2 + (N - 7) = N); two 1×1 convolutions form the
    head. N must be at least 7.
    """

    def __init__(
        self, num_classes: int, in_channels: int = 3, patch_size: int = 10, width: int = 32
    ) -> None:
        super().__init__()
        if patch_size < 7:
            raise ConfigError(f"patch_size must be >= 7, got {patch_size}")
        if num_classes < 2 or in_channels < 1 or width < 1:
            raise ConfigError(
                f"need num_classes >= 2, in_channels >= 1, width >= 1; got "
                f"{num_classes}, {in_channels}, {width}"
            )
        self.patch_size = patch_size
        self.in_channels = in_channels
        self.num_classes = num_classes
        last = patch_size - 6
        self.features = nn.Sequential(
            nn.Conv2d(in_channels, width, 3),
            nn.ReLU(),
            nn.Conv2d(width, width, 3),
            nn.ReLU(),
            nn.Conv2d(width, 2 * width, 3),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, last),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, 1),
            nn.ReLU(),
            nn.Conv2d(2 * width, num_classes, 1),
        )

    def dense(self, x: torch.Tensor) -> torch.Tensor:
        """Per-position logits of a map: `(B, C, H, W)` -> `(B, K, H - N + 1, W - N + 1)`."""
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise InputError(f"expected (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        if x.shape[2] < self.patch_size or x.shape[3] < self.patch_size:
            raise InputError(
                f"map {tuple(x.shape[2:])} is smaller than the patch {self.patch_size}"
            )
        return self.features(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits of patches: `(B, C, N, N)` -> `(B, K)`."""
        n = self.patch_size
        if x.ndim != 4 or tuple(x.shape[1:]) != (self.in_channels, n, n):
            raise InputError(f"expected (B, {self.in_channels}, {n}, {n}), got {tuple(x.shape)}")
        return self.features(x).flatten(1)


class _BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, in_planes: int, planes: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=1, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.shortcut: nn.Module = nn.Sequential()
        if stride != 1 or in_planes != planes:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_planes, planes, 1, stride=stride, bias=False), nn.BatchNorm2d(planes)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return F.relu(out + self.shortcut(x))


class ReducedResNet18(nn.Module):
    """Reduced ResNet18 of Lopez-Paz & Ranzato (GEM) as used by Mai et al. (2022): nf = 20.

    Stem 3×3 conv (stride 1) + BN + ReLU, four stages of two basic blocks with nf, 2nf, 4nf, 8nf
    channels and strides 1, 2, 2, 2, global average pooling (equal to Mai et al.'s 4×4 average
    pool for 32×32 inputs), one linear layer. Input `(B, in_channels, H, W)` -> logits `(B, K)`.
    About 1.1 M parameters for nf = 20.
    """

    def __init__(self, num_classes: int, in_channels: int = 3, nf: int = 20) -> None:
        super().__init__()
        if num_classes < 2 or in_channels < 1 or nf < 1:
            raise ConfigError(
                f"need num_classes >= 2, in_channels >= 1, nf >= 1; got {num_classes}, "
                f"{in_channels}, {nf}"
            )
        self.num_classes = num_classes
        self.in_channels = in_channels
        self.conv1 = nn.Conv2d(in_channels, nf, 3, stride=1, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(nf)
        layers: list[nn.Module] = []
        in_planes = nf
        for mult, stride in ((1, 1), (2, 2), (4, 2), (8, 2)):
            for s in (stride, 1):
                layers.append(_BasicBlock(in_planes, nf * mult, s))
                in_planes = nf * mult
        self.layers = nn.Sequential(*layers)
        self.linear = nn.Linear(in_planes, num_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise InputError(f"expected (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.layers(out)
        out = F.adaptive_avg_pool2d(out, 1).flatten(1)
        return self.linear(out)
