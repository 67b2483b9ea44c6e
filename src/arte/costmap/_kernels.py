"""numba kernels of the costmap (the observed fraction's counts)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def wheel_values(
    mask: np.ndarray,
    pad: int,
    k: int,
    stride: int,
    windows: np.ndarray,
    wheels: np.ndarray,
    values: np.ndarray,
    out: np.ndarray,
) -> None:
    """Per wheel, values[n] for the number n of True cells of `mask` (H, W) in each costmap
    cell's k x k wheel window (exact integer counts, mapped to float32 `values` (k² + 1,)).

    The map is `mask` padded with False by `pad` cells on every side; grid p's windows have
    their top-left at (row + i * stride, col + j * stride) in the padded frame, windows[p] =
    (row, col, rows, cols); wheel q of costmap cell (i, j) reads window (kr + i, kc + j) of
    grid p, wheels[q] = (p, kr, kc). out (Q, hc, wc) float32.
    """
    h, w = mask.shape
    n_q, hc, wc = out.shape
    pre = np.zeros((h, w + 1), np.int32)  # row prefix sums
    for r in range(h):
        for c in range(w):
            pre[r, c + 1] = pre[r, c] + mask[r, c]
    rows_max, cols_max = 0, 0
    for p in range(windows.shape[0]):
        rows_max, cols_max = max(rows_max, windows[p, 2]), max(cols_max, windows[p, 3])
    counts = np.zeros((windows.shape[0], rows_max, cols_max), np.int32)
    for p in range(windows.shape[0]):
        row0, col0, rows, cols = windows[p, 0], windows[p, 1], windows[p, 2], windows[p, 3]
        for i in range(rows):
            for j in range(cols):
                a = min(max(col0 + j * stride - pad, 0), w)
                b = min(max(col0 + j * stride + k - pad, 0), w)
                n = 0
                for r in range(row0 + i * stride - pad, row0 + i * stride + k - pad):
                    if 0 <= r < h:
                        n += pre[r, b] - pre[r, a]
                counts[p, i, j] = n
    for q in range(n_q):
        p, kr, kc = wheels[q, 0], wheels[q, 1], wheels[q, 2]
        for i in range(hc):
            for j in range(wc):
                out[q, i, j] = values[counts[p, kr + i, kc + j]]


@numba.njit(cache=True, nogil=True)
def body_hits(
    mask: np.ndarray, kernel: np.ndarray, stride: int, centre: int, out: np.ndarray
) -> None:
    """out[i, j] |= a True cell of `mask` (H, W) lies under the body of costmap cell (i, j).

    The body is `kernel` (2R+1, 2R+1) bool around the robot's centre cell (stride * i +
    centre, stride * j + centre). Each marked cell visits only the costmap cells within R of
    it: for a sparse mask (the constraint map's) a fraction of a pooling over the map.
    """
    w = mask.shape[1]
    hc, wc = out.shape
    rk = kernel.shape[0] // 2
    flat = mask.ravel()
    n8 = flat.shape[0] // 8
    words = flat[: 8 * n8].view(np.uint64)  # eight cells a test: most are clear
    for t in range(n8 + 1):
        if t < n8 and words[t] == 0:
            continue
        for f in range(8 * t, min(8 * t + 8, flat.shape[0])):
            if not flat[f]:
                continue
            r, c = f // w, f % w
            # the costmap rows i with |stride * i + centre - r| <= rk (and columns alike)
            i0 = max(0, -((centre + rk - r) // stride))
            i1 = min(hc - 1, (r + rk - centre) // stride)
            j0 = max(0, -((centre + rk - c) // stride))
            j1 = min(wc - 1, (c + rk - centre) // stride)
            for i in range(i0, i1 + 1):
                dr = r - (stride * i + centre) + rk
                for j in range(j0, j1 + 1):
                    if kernel[dr, c - (stride * j + centre) + rk]:
                        out[i, j] = True


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"})
def readout_columns(
    p: np.ndarray,
    logits: np.ndarray,
    index: np.ndarray,
    median: bool,
    cost: np.ndarray,
    entropy: np.ndarray,
) -> None:
    """Cost and entropy of each column of class probabilities p (K, n) float32, written at
    the flat cells `index` (n,) of cost and entropy; where p has one more column than
    `index`, that last column's values first fill every cell.

    Cost: the median class / (K - 1) (`median`; float64) or E[class] / (K - 1); entropy over
    log K; both in [0, 1]: column by column what `supervision.cost.median_level`,
    `expected_level` and `normalised_entropy` compute on arrays (equal within float
    rounding). Where p is the softmax of `logits` (K, n) (else pass a (0, 0) array), the
    entropy takes one logarithm a column: log p_c = z_c - z_max + log p_max.
    """
    k, n = p.shape
    log_k = np.float32(np.log(k))
    m = index.shape[0]
    from_logits = logits.shape[0] > 0
    for t in range(n - 1, -1, -1):  # the fill column first
        if median:
            total = 0.0
            for c in range(k):
                total += np.float64(p[c, t])
            half = 0.5 * (total if total > 0 else 1.0)
            cdf = 0.0  # P(class < c)
            first, below = k - 1, 0.0
            for c in range(k):
                nxt = cdf + np.float64(p[c, t])
                if nxt >= half or c == k - 1:
                    first, below = c, cdf
                    break
                cdf = nxt
            pk = np.float64(p[first, t])
            frac = (half - below) / pk if pk > 0 else 0.5
            med = first - 0.5 + min(max(frac, 0.0), 1.0)
            v = np.float32(min(max(med / (k - 1), 0.0), 1.0))
        else:
            e = np.float32(0.0)
            for c in range(k):
                e += p[c, t] * (np.float32(c) / np.float32(k - 1))
            v = min(max(e, np.float32(0.0)), np.float32(1.0))
        h = np.float32(0.0)
        if from_logits:
            top = 0
            for c in range(1, k):
                if logits[c, t] > logits[top, t]:
                    top = c
            # log p_c = z_c - z_top + log p_top (the softmax's own normaliser), in float64:
            # the logits' differences cancel
            log_top = np.log(max(np.float64(p[top, t]), 1e-12))
            z_top = np.float64(logits[top, t])
            acc = 0.0
            for c in range(k):
                acc -= np.float64(p[c, t]) * (np.float64(logits[c, t]) - z_top + log_top)
            h = np.float32(acc)
        else:
            for c in range(k):
                q = p[c, t]
                h -= q * np.log(max(q, np.float32(1e-12)))
        u = min(max(h / log_k, np.float32(0.0)), np.float32(1.0))
        if t >= m:
            cost[:] = v
            entropy[:] = u
        else:
            cost[index[t]] = v
            entropy[index[t]] = u


__all__ = ["body_hits", "readout_columns", "wheel_values"]
