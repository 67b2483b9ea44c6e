"""WheelPatchNet: the RTE model Π_θ shaped like the patch it reads, so a costmap costs little.

A C_n patch is four N/2 x N/2 wheel patches (paper Sec. IV-B). The network embeds each wheel
patch on its own (a convolution with kernel = stride = N/2, then a 1 x 1 layer), combines the
2 x 2 wheel embeddings (a 2 x 2 convolution), and classifies (two 1 x 1 layers):

    (B, 3, N, N) -> conv k=N/2 s=N/2 -> (B, C, 2, 2) -> 1x1 -> conv 2x2 -> (B, 2C, 1, 1) -> 1x1 -> K

Applied to a whole map it is fully convolutional with an output stride of N/2 cells: output
(i, j) is exactly the model on the patch whose top-left cell is (i * N/2, j * N/2). At the
default costmap stride (one wheel patch, 5 cells) the whole 400 x 400 map is one pass of about
0.1 GMAC; a finer stride s (dividing N/2) runs (N/2 / s)^2 shifted passes. A plain 3-layer
3 x 3 CNN evaluated at every cell costs 1.7 GFLOP for the same map.
"""

from __future__ import annotations

import torch
from torch import nn

from arte.core.errors import ConfigError, InputError


class WheelPatchNet(nn.Module):
    """Π_θ: (B, C_in, N, N) nature-cost patches -> (B, K) logits, dense over maps at stride N/2.

    Args:
        num_classes: K.
        in_channels: channels of C_n (3: height, slope, roughness).
        patch_size: N, even (10 = 0.5 m at 0.05 m cells).
        width: channels of a wheel embedding; the combined embedding has 2 * width.
    """

    def __init__(
        self, num_classes: int = 10, in_channels: int = 3, patch_size: int = 10, width: int = 32
    ) -> None:
        super().__init__()
        if patch_size < 2 or patch_size % 2:
            raise ConfigError(f"patch_size must be even and >= 2, got {patch_size}")
        if num_classes < 2 or in_channels < 1 or width < 1:
            raise ConfigError(
                f"need num_classes >= 2, in_channels >= 1, width >= 1; got "
                f"{num_classes}, {in_channels}, {width}"
            )
        self.patch_size = patch_size
        self.wheel = patch_size // 2
        self.in_channels = in_channels
        self.num_classes = num_classes
        self.features = nn.Sequential(
            nn.Conv2d(in_channels, width, self.wheel, stride=self.wheel),
            nn.ReLU(),
            nn.Conv2d(width, width, 1),
            nn.ReLU(),
            nn.Conv2d(width, 2 * width, 2),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, 1),
            nn.ReLU(),
            nn.Conv2d(2 * width, num_classes, 1),
        )

    @property
    def native_stride(self) -> int:
        """Output stride of one dense pass, in cells (N/2)."""
        return self.wheel

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits of patches: (B, C, N, N) -> (B, K)."""
        n = self.patch_size
        if x.ndim != 4 or tuple(x.shape[1:]) != (self.in_channels, n, n):
            raise InputError(f"expected (B, {self.in_channels}, {n}, {n}), got {tuple(x.shape)}")
        return self.features(x).flatten(1)

    def embed(self, x: torch.Tensor, stride: int) -> torch.Tensor:
        """Wheel embeddings over a map: (B, C_in, H, W) -> (B, width, H', W'), output (i, j)
        being the embedding of the N/2 x N/2 window with top-left (i * stride, j * stride)."""
        conv = self.features[0]
        assert isinstance(conv, nn.Conv2d)
        e = torch.relu_(torch.nn.functional.conv2d(x, conv.weight, conv.bias, stride=stride))
        return torch.relu_(self.features[2](e))

    def combine(self, e: torch.Tensor) -> torch.Tensor:
        """Logits from four wheel embeddings: (B, 4 width, h, w) holding FL, FR, RL, RR (the
        mosaic's quadrants in row-major order) -> (B, K, h, w); the 2 x 2 combination as one
        1 x 1 convolution over their concatenation."""
        conv = self.features[4]
        assert isinstance(conv, nn.Conv2d)
        w = conv.weight  # (2C, C, 2, 2)
        w_cat = torch.cat([w[:, :, 0, 0], w[:, :, 0, 1], w[:, :, 1, 0], w[:, :, 1, 1]], dim=1)
        z = torch.relu_(torch.nn.functional.conv2d(e, w_cat[:, :, None, None], conv.bias))
        return self.features[6:](z)

    def dense(self, x: torch.Tensor, stride: int | None = None) -> torch.Tensor:
        """Per-patch logits over a map: (B, C, H, W) -> (B, K, H', W').

        Output (i, j) is `forward` on the patch whose top-left cell is (i * stride, j * stride);
        H' = (H - N) // stride + 1. `stride` must divide N/2 (default N/2).
        """
        s = self.wheel if stride is None else int(stride)
        if s < 1 or self.wheel % s:
            raise InputError(f"stride must divide {self.wheel}, got {stride}")
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise InputError(f"expected (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        b, _, h, w = x.shape
        n = self.patch_size
        if h < n or w < n:
            raise InputError(f"map {(h, w)} is smaller than the patch {n}")
        if s == self.wheel:
            return self.features(x)[:, :, : (h - n) // s + 1, : (w - n) // s + 1]
        ho, wo = (h - n) // s + 1, (w - n) // s + 1
        out = x.new_empty((b, self.num_classes, ho, wo))
        k = self.wheel // s
        for dy in range(k):
            for dx in range(k):
                sub = self.features(x[:, :, dy * s :, dx * s :])
                rows = out[:, :, dy::k, dx::k]
                rows.copy_(sub[:, :, : rows.shape[2], : rows.shape[3]])
        return out
