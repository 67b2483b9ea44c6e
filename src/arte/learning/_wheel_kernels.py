"""numba kernel of Π_θ's pooled wheel embedding over a map, for the costmap (inference only).

torch's CPU 1 x 1 convolution on a 3-channel map and its max pooling read and write the 32
per-cell features of every cell several times; this kernel computes each cell's features in
registers and folds them into its wheel window's max and sum at once (BENCHMARKS.md, "The
pooled wheel embedding"). `WheelPatchNet.embed_map` calls it; training keeps torch's autograd.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"})
def pooled_wheels(
    x: np.ndarray, weight: np.ndarray, bias: np.ndarray, k: int, stride: int, out: np.ndarray
) -> None:
    """out[:C, i, j] = max and out[C:, i, j] = mean, over the k x k window with top-left
    (i * stride, j * stride) of `x` (C_in, H, W), of relu(weight @ x[:, r, c] + bias) (C
    features a cell; weight (C_in, C), transposed so that a channel's weights are contiguous;
    bias (C,)); out (2 C, H', W') float32."""
    cin = x.shape[0]
    c = weight.shape[1]
    ho, wo = out.shape[1], out.shape[2]
    inv = np.float32(1.0 / (k * k))
    zero = np.float32(0.0)
    mx = np.empty(c, np.float32)
    sm = np.empty(c, np.float32)
    v = np.empty(c, np.float32)
    for i in range(ho):
        for j in range(wo):
            mx[:] = zero  # relu's outputs are >= 0
            sm[:] = zero
            r0, c0 = i * stride, j * stride
            for r in range(r0, r0 + k):
                for q in range(c0, c0 + k):
                    v[:] = bias
                    for m in range(cin):
                        xm = x[m, r, q]
                        for ch in range(c):
                            v[ch] += weight[m, ch] * xm
                    for ch in range(c):
                        a = max(v[ch], zero)
                        mx[ch] = max(mx[ch], a)
                        sm[ch] += a
            for ch in range(c):
                out[ch, i, j] = mx[ch]
                out[c + ch, i, j] = sm[ch] * inv


__all__ = ["pooled_wheels"]
