"""numba kernel of Π_θ's pooled wheel embedding over a map, for the costmap (inference only).

torch's CPU 1 x 1 convolution on a 3-channel map and its max pooling read and write the 32
per-cell features of every cell several times; this kernel computes each cell's features once,
in a row buffer, and folds them into the max and sum of every wheel window that holds the cell,
for all the windows (wheel phases) a costmap needs at once (BENCHMARKS.md, "The pooled wheel
embedding" and "Issue 23"). A cell whose inputs are all zero (unobserved, or the padding) has
the bias as its pre-activation, without the products. `WheelPatchNet.embed_windows` calls it;
training keeps torch's autograd.

Every window still folds its cells in row-major order and every feature is the same sum of
products in the same order, so the values are those of one window at a time, to the bit.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"})
def pooled_windows(
    x: np.ndarray,
    weight: np.ndarray,
    bias: np.ndarray,
    k: int,
    stride: int,
    windows: np.ndarray,
    out: np.ndarray,
) -> None:
    """The pooled wheel embeddings of several window grids of one map.

    For grid p, windows[p] = (row, col, rows, cols): out[p, :C, i, j] = max and
    out[p, C:, i, j] = mean, over the k x k window of `x` (C_in, H, W) with top-left
    (row + i * stride, col + j * stride), of relu(weight @ x[:, r, c] + bias), for i < rows,
    j < cols (C features a cell; weight (C_in, C), transposed so that a channel's weights are
    contiguous; bias (C,)). out (P, 2 C, max rows, max cols) float32; the windows must lie
    inside `x`.
    """
    cin = x.shape[0]
    c = weight.shape[1]
    n_grids = windows.shape[0]
    inv = np.float32(1.0 / (k * k))
    zero = np.float32(0.0)
    # the rows and columns any window reads
    r_lo, r_hi = x.shape[1], 0
    c_lo, c_hi = x.shape[2], 0
    for p in range(n_grids):
        r_lo = min(r_lo, windows[p, 0])
        r_hi = max(r_hi, windows[p, 0] + stride * (windows[p, 2] - 1) + k)
        c_lo = min(c_lo, windows[p, 1])
        c_hi = max(c_hi, windows[p, 1] + stride * (windows[p, 3] - 1) + k)
    # per grid, a ring of window rows being folded (a map row lies in up to ceil(k / stride))
    ring = (k + stride - 1) // stride
    w_max = out.shape[3]
    mx = np.zeros((n_grids, ring, w_max, c), np.float32)
    sm = np.zeros((n_grids, ring, w_max, c), np.float32)
    # A cell whose inputs are all zero has the features relu(bias). A window folds such cells
    # lazily: it counts them until its first other cell, then starts from the max and sum the
    # fold would have reached (`zsum[n]`: n of them added one by one, as the fold adds them).
    lazy = np.zeros((n_grids, ring, w_max), np.int64)  # -1: folding; else zero cells counted
    rb = np.empty(c, np.float32)
    for ch in range(c):
        rb[ch] = max(bias[ch], zero)
    zsum = np.zeros((k * k + 1, c), np.float32)
    for n in range(1, k * k + 1):
        for ch in range(c):
            zsum[n, ch] = zsum[n - 1, ch] + rb[ch]
    feat = np.empty((max(c_hi - c_lo, 0), c), np.float32)
    blank = np.empty(max(c_hi - c_lo, 0), np.bool_)
    v = np.empty(c, np.float32)
    for r in range(r_lo, r_hi):
        # this row's per-cell features
        for q in range(c_lo, c_hi):
            qf = q - c_lo
            nonzero = False
            for m in range(cin):
                nonzero |= x[m, r, q] != zero
            blank[qf] = not nonzero
            if not nonzero:  # weight * 0 adds nothing: the bias
                for ch in range(c):
                    feat[qf, ch] = rb[ch]
                continue
            for ch in range(c):
                v[ch] = bias[ch]
            for m in range(cin):
                xm = x[m, r, q]
                for ch in range(c):
                    v[ch] += weight[m, ch] * xm
            for ch in range(c):
                feat[qf, ch] = max(v[ch], zero)
        # folded into every window row of every grid that holds row r
        for p in range(n_grids):
            row0, col0, rows, cols = windows[p, 0], windows[p, 1], windows[p, 2], windows[p, 3]
            dr = r - row0
            if dr < 0:
                continue
            # the windows i with i * stride <= dr < i * stride + k
            i_first = max(0, (dr - k + stride) // stride)
            i_last = min(rows - 1, dr // stride)
            for i in range(i_first, i_last + 1):
                slot = i % ring
                if dr == i * stride:
                    for j in range(cols):
                        lazy[p, slot, j] = 0
                for j in range(cols):
                    q0 = col0 + j * stride - c_lo
                    n = lazy[p, slot, j]
                    if n >= 0:
                        all_blank = True
                        for q in range(q0, q0 + k):
                            all_blank &= blank[q]
                        if all_blank:
                            lazy[p, slot, j] = n + k
                            continue
                        for ch in range(c):  # relu's outputs are >= 0
                            mx[p, slot, j, ch] = rb[ch] if n > 0 else zero
                            sm[p, slot, j, ch] = zsum[n, ch]
                        lazy[p, slot, j] = -1
                    for q in range(q0, q0 + k):
                        for ch in range(c):
                            mx[p, slot, j, ch] = max(mx[p, slot, j, ch], feat[q, ch])
                            sm[p, slot, j, ch] += feat[q, ch]
                if dr == i * stride + k - 1:  # the window row is complete
                    for j in range(cols):
                        if lazy[p, slot, j] >= 0:  # every cell blank
                            for ch in range(c):
                                out[p, ch, i, j] = rb[ch]
                                out[p, c + ch, i, j] = zsum[k * k, ch] * inv
                        else:
                            for ch in range(c):
                                out[p, ch, i, j] = mx[p, slot, j, ch]
                                out[p, c + ch, i, j] = sm[p, slot, j, ch] * inv


__all__ = ["pooled_windows"]
