"""WheelPatchNet: the RTE model Π_θ shaped like the patch it reads, so a costmap costs little.

A C_n patch is four N/2 x N/2 wheel patches (paper Sec. IV-B). The network embeds each wheel
patch on its own, combines the 2 x 2 wheel embeddings (a 2 x 2 convolution), and classifies
(two 1 x 1 layers). A wheel patch is embedded in one of two ways (`wheel`):

- "pooled" (the default): a 1 x 1 layer gives every cell `cell_width` features; their max and
  their mean over the wheel patch are the wheel's embedding. A wheel feels its patch's worst
  step and its average relief (the reference's max and mean features), wherever in the patch
  they lie. Held out by seed it reaches 0.93-1.17 x the
  gradient-boosted reference's Spearman where "conv" reached 0.82-0.83 x (docs/arte.md).
- "conv": one convolution with kernel = stride = N/2 (a linear map of the patch), then 1 x 1.

    (B, 3, N, N) -> wheel embedding -> (B, C, 2, 2) -> conv 2x2 -> (B, 2C, 1, 1) -> 1x1 -> K

Applied to a whole map it is fully convolutional: the per-cell features are computed once
(`prepare`), the wheel embeddings at the costmap's stride s are a pooling (or strided
convolution) of them, and the four wheels of every patch are embeddings N/2 / s apart (a
dilated 2 x 2 convolution). Output (i, j) is exactly the model on the patch whose top-left
cell is (i * s, j * s). For a costmap, `embed_windows` embeds all the wheel phases it needs in
one numba pass over the map (without autograd), and `footprint_logits` computes the costmap's
logits only where the map was observed (the costmap's sparse pass, issue 32).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from arte.core.errors import ConfigError, InputError

WHEEL_EMBEDDINGS = ("pooled", "conv")


class WheelPatchNet(nn.Module):
    """Π_θ: (B, C_in, N, N) nature-cost patches -> (B, K) logits, dense over maps at stride N/2.

    Args:
        num_classes: K.
        in_channels: channels of C_n (3: height, slope, roughness).
        patch_size: N, even (10 = 0.5 m at 0.05 m cells).
        width: the combined embedding has 2 * width channels; "conv"'s wheel embedding width.
        wheel: how a wheel patch is embedded (the module docstring): "pooled" (per-cell
            features, max- and mean-pooled over the wheel patch: 2 * `cell_width` channels)
            or "conv" (one convolution with kernel = stride = N/2, then 1 x 1: `width`).
        cell_width: channels of the per-cell features of "pooled".
    """

    def __init__(
        self,
        num_classes: int = 10,
        in_channels: int = 3,
        patch_size: int = 10,
        width: int = 32,
        wheel: str = "pooled",
        cell_width: int = 32,
    ) -> None:
        super().__init__()
        if patch_size < 2 or patch_size % 2:
            raise ConfigError(f"patch_size must be even and >= 2, got {patch_size}")
        if num_classes < 2 or in_channels < 1 or width < 1 or cell_width < 1:
            raise ConfigError(
                f"need num_classes >= 2, in_channels >= 1, width >= 1, cell_width >= 1; got "
                f"{num_classes}, {in_channels}, {width}, {cell_width}"
            )
        if wheel not in WHEEL_EMBEDDINGS:
            raise ConfigError(f"wheel must be one of {WHEEL_EMBEDDINGS}, got {wheel!r}")
        self.patch_size = patch_size
        self.wheel = patch_size // 2
        self.in_channels = in_channels
        self.num_classes = num_classes
        self.wheel_embedding = wheel
        if wheel == "pooled":
            self.cell: nn.Module = nn.Sequential(nn.Conv2d(in_channels, cell_width, 1), nn.ReLU())
            self.embed_channels = 2 * cell_width
        else:
            self.cell = nn.Identity()
            self.wheel_conv = nn.Conv2d(in_channels, width, self.wheel, stride=self.wheel)
            self.wheel_proj = nn.Conv2d(width, width, 1)
            self.embed_channels = width
        self.pair = nn.Conv2d(self.embed_channels, 2 * width, 2)
        self.head = nn.Sequential(
            nn.Conv2d(2 * width, 2 * width, 1), nn.ReLU(), nn.Conv2d(2 * width, num_classes, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits of patches: (B, C, N, N) -> (B, K)."""
        n = self.patch_size
        if x.ndim != 4 or tuple(x.shape[1:]) != (self.in_channels, n, n):
            raise InputError(f"expected (B, {self.in_channels}, {n}, {n}), got {tuple(x.shape)}")
        if self.wheel_embedding == "pooled":
            return self._forward_pooled(x)
        e = self.embed(x, self.wheel)  # (B, width, 2, 2): the four wheels
        return self.head(torch.relu(self.pair(e))).flatten(1)

    def _forward_pooled(self, x: torch.Tensor) -> torch.Tensor:
        """`forward` of "pooled" as matrix products (`pooled_logits` on the module's own
        parameters)."""
        assert isinstance(self.cell, nn.Sequential)
        cell, pair, h0, h2 = self.cell[0], self.pair, self.head[0], self.head[2]
        assert isinstance(cell, nn.Conv2d) and isinstance(h0, nn.Conv2d)
        assert isinstance(h2, nn.Conv2d)
        assert cell.bias is not None and pair.bias is not None
        assert h0.bias is not None and h2.bias is not None
        return self.pooled_logits(x, {
            "cell.0.weight": cell.weight, "cell.0.bias": cell.bias,
            "pair.weight": pair.weight, "pair.bias": pair.bias,
            "head.0.weight": h0.weight, "head.0.bias": h0.bias,
            "head.2.weight": h2.weight, "head.2.bias": h2.bias,
        })  # fmt: skip

    def pooled_logits(self, x: torch.Tensor, params: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The "pooled" network's logits of patches x (B, C, N, N) under `params`, tensors
        keyed and shaped like `named_parameters()` (the module's own, or MIR's virtual step's:
        `retrieval.mir_scores` calls this instead of `torch.func.functional_call`, whose
        reparametrisation of the module cost more than the forward itself on a batch of 50).

        The same function as the convolutions (`embed`, `pair`, `head`: 1 x 1 layers are
        products over the channels, the 2 x 2 pair layer one over the four wheels'
        concatenated embeddings), equal within float rounding, and several times faster on
        the small batches of an online step (torch's pooling and convolution kernels cost
        ~0.1-0.7 ms a call on a batch of 10-50 patches; the learning stage of `arte bench
        cycle`)."""
        if self.wheel_embedding != "pooled":
            raise ConfigError('pooled_logits needs the "pooled" wheel embedding')
        b, c, w = x.shape[0], self.in_channels, self.wheel
        # (B, C, 2, w, 2, w) -> (B, wheel row, wheel col, w, w, C): each wheel's cells, in
        # the FL, FR, RL, RR order of the pair layer's (0, 0), (0, 1), (1, 0), (1, 1) taps
        cells = x.reshape(b, c, 2, w, 2, w).permute(0, 2, 4, 3, 5, 1).reshape(-1, c)
        cw = params["cell.0.weight"]
        f = torch.relu(torch.addmm(params["cell.0.bias"], cells, cw.reshape(-1, c).T))
        f = f.reshape(b, 4, w * w, -1)
        e = torch.cat([f.amax(2), f.mean(2)], dim=2)  # (B, 4, E): max, then mean, per wheel
        pw = params["pair.weight"]  # (D, E, 2, 2) -> (D, 4 E) in (wheel, channel) order
        pair_w = pw.permute(0, 2, 3, 1).reshape(pw.shape[0], -1)
        z = torch.relu(torch.addmm(params["pair.bias"], e.reshape(b, -1), pair_w.T))
        w0, w2 = params["head.0.weight"], params["head.2.weight"]
        hidden = torch.relu(torch.addmm(params["head.0.bias"], z, w0.reshape(w0.shape[0], -1).T))
        return torch.addmm(params["head.2.bias"], hidden, w2.reshape(w2.shape[0], -1).T)

    def prepare(self, x: torch.Tensor) -> torch.Tensor:
        """Per-cell features of a map, (B, C_in, H, W) -> (B, C', H, W) (the identity for
        "conv"): what `embed_prepared` pools. A map's costmap computes it once for all the
        wheel phases."""
        return self.cell(x)

    def embed_prepared(self, p: torch.Tensor, stride: int) -> torch.Tensor:
        """Wheel embeddings from `prepare`'s features: (B, C', H, W) -> (B, E, H', W'),
        output (i, j) being the embedding of the N/2 x N/2 window with top-left
        (i * stride, j * stride)."""
        w = self.wheel
        if self.wheel_embedding == "pooled":
            return torch.cat(
                [
                    torch.nn.functional.max_pool2d(p, w, stride),
                    torch.nn.functional.avg_pool2d(p, w, stride),
                ],
                dim=1,
            )
        conv = self.wheel_conv
        e = torch.relu_(torch.nn.functional.conv2d(p, conv.weight, conv.bias, stride=stride))
        return torch.relu_(self.wheel_proj(e))

    def embed_windows(
        self, x: torch.Tensor, stride: int, windows: Sequence[tuple[int, int, int, int]]
    ) -> list[torch.Tensor]:
        """`embed` of several window grids of one map, for a costmap's wheel phases.

        For each (row, col, rows, cols) of `windows`, the (1, E, rows, cols) wheel embeddings
        of the N/2 x N/2 windows of `x` (1, C_in, H, W) with top-left (row + i * stride,
        col + j * stride): `embed(x[..., row:, col:], stride)[..., :rows, :cols]`. Without
        autograd the "pooled" embedding runs as one numba pass over the map
        (`_wheel_kernels.pooled_windows`: each cell's features once, for all the grids), with
        the same values; otherwise torch's `embed` per grid.
        """
        w = self.wheel
        if x.ndim != 4 or x.shape[0] != 1 or x.shape[1] != self.in_channels:
            raise InputError(f"expected (1, {self.in_channels}, H, W), got {tuple(x.shape)}")
        _, _, h, wd = x.shape
        for row, col, rows, cols in windows:
            if (
                min(row, col) < 0
                or min(rows, cols) < 1
                or stride < 1
                or (row + stride * (rows - 1) + w > h or col + stride * (cols - 1) + w > wd)
            ):
                raise InputError(
                    f"window grid {(row, col, rows, cols)} at stride {stride} leaves the map "
                    f"{(h, wd)} (windows of {w} cells)"
                )
        if not windows:
            return []
        if self.wheel_embedding != "pooled" or torch.is_grad_enabled():
            return [
                self.embed(
                    x[:, :, r : r + stride * (n - 1) + w, c : c + stride * (m - 1) + w], stride
                )
                for r, c, n, m in windows
            ]
        from arte.learning._wheel_kernels import pooled_windows

        assert isinstance(self.cell, nn.Sequential)
        lin = self.cell[0]
        assert isinstance(lin, nn.Conv2d)
        xs = np.ascontiguousarray(x[0].detach().numpy(), np.float32)
        grid = np.asarray(windows, np.int64).reshape(-1, 4)
        out = np.empty(
            (len(grid), self.embed_channels, int(grid[:, 2].max()), int(grid[:, 3].max())),
            np.float32,
        )
        weight = np.ascontiguousarray(lin.weight.detach().numpy()[:, :, 0, 0].T, np.float32)
        bias = np.ascontiguousarray(lin.bias.detach().numpy(), np.float32)  # type: ignore[union-attr]
        pooled_windows(xs, weight, bias, w, stride, grid, out)
        t = torch.from_numpy(out)
        return [t[p : p + 1, :, :rows, :cols] for p, (_, _, rows, cols) in enumerate(windows)]

    def footprint_logits(
        self,
        x: torch.Tensor,
        pad: int,
        stride: int,
        windows: npt.ArrayLike,
        wheels: npt.ArrayLike,
        shape: tuple[int, int],
        mask: npt.NDArray[np.bool_] | None = None,
    ) -> list[tuple[torch.Tensor, torch.Tensor]] | None:
        """A costmap's logits from the wheel windows of a map, computed only where a footprint
        holds a non-blank cell (the costmap's sparse pass; None for "conv", with autograd, or
        for a map with a non-finite value).

        The map is `x` (1, C_in, H, W), where `mask` (H, W) is given only its True cells (the
        others read zero: for a finite x, x × mask), zero-padded by `pad` cells in the frame of
        `windows` ((P, 4): grids of wheel windows (row, col, rows, cols), as for
        `embed_windows`). Costmap cell (i, j) of `shape` at heading h has the four wheels
        wheels[h] = [(p, kr, kc), ...] ((H, 4, 3); FL, FR, RL, RR): window (kr + i, kc + j) of
        grid p. Returns per heading the flat (row-major) indices (n,) of the cells whose
        footprint holds a non-blank cell and the (K, n + 1) logits of those cells, then (the
        last column) of a footprint whose four windows are blank (all inputs zero): every
        other cell's.

        The same function as `combine` on `embed_windows`'s embeddings, arranged for less
        work: one numba pass embeds only the windows that hold a non-blank cell
        (`_wheel_kernels.pooled_window_table`), the 2 x 2 combination's first layer is split
        by wheel (z = b + sum_q W_q e_q) so each window's products with the weights of the
        wheels that read it are one matrix product per grid (a blank window's are one row),
        summed per cell by a gather (`gather_wheels`), and the head runs on the cells with a
        non-blank window as matrix products (no convolution, no copies of the map's
        embeddings). It reads the weights only (no module is called: the training mode does
        not matter). Equal to `combine` within float rounding (the sums in another order).
        """
        if self.wheel_embedding != "pooled" or torch.is_grad_enabled():
            return None
        from arte.learning._wheel_kernels import gather_wheels, pooled_window_table

        assert isinstance(self.cell, nn.Sequential)
        lin, head0, head2 = self.cell[0], self.head[0], self.head[2]
        assert isinstance(lin, nn.Conv2d) and lin.bias is not None
        assert isinstance(head0, nn.Conv2d) and isinstance(head2, nn.Conv2d)
        assert head2.bias is not None and self.pair.bias is not None
        if x.ndim != 4 or x.shape[0] != 1 or x.shape[1] != self.in_channels:
            raise InputError(f"expected (1, {self.in_channels}, H, W), got {tuple(x.shape)}")
        hc, wc = shape
        grid = np.asarray(windows, np.int64)
        wh = np.asarray(wheels, np.int64)
        if grid.ndim != 2 or grid.shape[1] != 4 or wh.ndim != 3 or wh.shape[1:] != (4, 3):
            raise InputError(
                f"windows must be (P, 4) and wheels (headings, 4, 3), got {grid.shape}, {wh.shape}"
            )
        n_grids = len(grid)
        if stride < 1 or pad < 0 or n_grids == 0 or (grid[:, 2:] < 1).any() or hc < 1 or wc < 1:
            raise InputError(f"window grids {grid.tolist()} at stride {stride}, pad {pad}")
        p_of = wh[..., 0]
        if (p_of < 0).any() or (p_of >= n_grids).any() or (wh[..., 1:] < 0).any():
            raise InputError(f"wheels {wh.tolist()} do not fit the window grids {grid.tolist()}")
        if (wh[..., 1] + hc > grid[p_of, 2]).any() or (wh[..., 2] + wc > grid[p_of, 3]).any():
            raise InputError(f"wheels {wh.tolist()} do not fit the window grids {grid.tolist()}")
        xs = np.ascontiguousarray(x[0].detach().numpy(), np.float32)
        if mask is None:
            m = np.zeros((0, 0), np.uint8)
        elif mask.shape != xs.shape[1:] or mask.dtype != np.bool_:
            raise InputError(f"mask must be a {xs.shape[1:]} bool array, got {mask.shape}")
        else:
            m = np.ascontiguousarray(mask).view(np.uint8)
        weight = np.ascontiguousarray(lin.weight.detach().numpy()[:, :, 0, 0].T)
        bias = lin.bias.detach().numpy()
        c_all = weight.shape[1]
        rows_max, cols_max = grid[:, 2:].max(axis=0)
        n_rows = rows_max * cols_max + 1
        emb_out = np.empty(n_grids * n_rows * 2 * c_all, np.float32)
        index = np.empty((n_grids, rows_max, cols_max), np.int32)
        # the inputs' ranges, widened to hold 0 (the blank cells'): the kernel computes only
        # the per-cell features that can be non-zero on them (the others' embedding columns
        # are zero, and so are their products: exact; a third of them, measured)
        flat = xs.reshape(len(xs), -1)
        lo, hi = np.minimum(flat.min(axis=1), 0), np.maximum(flat.max(axis=1), 0)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            return None  # a NaN or an infinity: the kernel assumes finite inputs
        live = np.empty(c_all, np.int64)
        counts, n_live = pooled_window_table(
            xs, m, pad, weight, bias, self.wheel, stride, grid, emb_out, index, lo, hi, live
        )
        live = live[:n_live]
        emb = emb_out[: n_grids * n_rows * 2 * n_live].reshape(n_grids, n_rows, 2 * n_live)
        # per grid and wheel that reads it (q = 0..3, the pair layer's (q // 2, q % 2)): the
        # products of emb[p]'s rows with the wheel's weights, one matrix product each, in
        # table (R, D) from row start[p, q]
        pw = self.pair.weight.detach()  # (D, E, 2, 2)
        d = pw.shape[0]
        if len(live) < c_all:  # the live features' max, then their mean
            pw = torch.index_select(pw, 1, torch.from_numpy(np.concatenate([live, live + c_all])))
        by_wheel = pw.permute(2, 3, 0, 1).reshape(4, d, -1)  # (4, D, E'): FL, FR, RL, RR
        used = np.zeros((n_grids, 4), np.bool_)
        used[p_of, np.arange(4)] = True
        start = np.zeros((n_grids, 4), np.int64)
        start.ravel()[1:] = np.cumsum((used * (counts + 1)[:, None]).ravel())[:-1]
        table = torch.empty((int((used * (counts + 1)[:, None]).sum()), d))
        emb_t = torch.from_numpy(emb)
        for p, q in zip(*np.nonzero(used), strict=True):
            n = int(counts[p]) + 1
            a = int(start[p, q])
            torch.mm(emb_t[p, :n], by_wheel[q].T, out=table[a : a + n])
        table_np = table.numpy()
        pair_bias = self.pair.bias.detach().numpy()
        z = np.empty((hc * wc + 1, d), np.float32)
        z_t = torch.from_numpy(z)
        w0, b0 = head0.weight.detach()[:, :, 0, 0], head0.bias
        w2, b2 = head2.weight.detach()[:, :, 0, 0], head2.bias.detach()[:, None]
        out_h = []
        active = np.empty(hc * wc, np.int64)
        wheel_rows = np.concatenate([wh, start[p_of, np.arange(4)][..., None]], axis=2)
        for per in wheel_rows:
            n = gather_wheels(index, table_np, per, pair_bias, hc, wc, z, active)
            hidden = torch.relu_(torch.nn.functional.linear(z_t[: n + 1], w0, b0))
            # (K, n + 1): classes first, so the softmax over them runs along the cells
            logits = torch.addmm(b2, w2, hidden.T)
            out_h.append((torch.from_numpy(active[:n].copy()), logits))
        return out_h

    def embed(self, x: torch.Tensor, stride: int) -> torch.Tensor:
        """Wheel embeddings over a map: (B, C_in, H, W) -> (B, E, H', W'), output (i, j)
        being the embedding of the N/2 x N/2 window with top-left (i * stride, j * stride)."""
        return self.embed_prepared(self.prepare(x), stride)

    def combine(self, e: torch.Tensor) -> torch.Tensor:
        """Logits from four wheel embeddings: (B, 4 width, h, w) holding FL, FR, RL, RR (the
        mosaic's quadrants in row-major order) -> (B, K, h, w); the 2 x 2 combination as one
        1 x 1 convolution over their concatenation."""
        w = self.pair.weight  # (2C, C, 2, 2)
        w_cat = torch.cat([w[:, :, 0, 0], w[:, :, 0, 1], w[:, :, 1, 0], w[:, :, 1, 1]], dim=1)
        z = torch.relu_(torch.nn.functional.conv2d(e, w_cat[:, :, None, None], self.pair.bias))
        return self.head(z)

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
        _, _, h, w = x.shape
        n = self.patch_size
        if h < n or w < n:
            raise InputError(f"map {(h, w)} is smaller than the patch {n}")
        e = self.embed(x, s)
        # the four wheels of the patch at (i, j) are the embeddings k = N/2 / s apart
        k = self.wheel // s
        z = torch.relu(torch.nn.functional.conv2d(e, self.pair.weight, self.pair.bias, dilation=k))
        return self.head(z)[:, :, : (h - n) // s + 1, : (w - n) // s + 1]


__all__ = ["WHEEL_EMBEDDINGS", "WheelPatchNet"]
