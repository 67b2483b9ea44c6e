"""numba kernels of Π_θ's pooled wheel embedding over a map, for the costmap (inference only).

torch's CPU 1 x 1 convolution on a 3-channel map and its max pooling read and write the 32
per-cell features of every cell several times; these kernels compute each cell's features once,
in a row buffer, and fold them into the max and sum of every wheel window that holds the cell,
for all the windows (wheel phases) a costmap needs at once (BENCHMARKS.md, "The pooled wheel
embedding" and "Issue 23"). Training keeps torch's autograd.

- `pooled_windows` (`WheelPatchNet.embed_windows`, the costmap's dense pass): every window of
  every grid; a cell whose inputs are all zero (unobserved, or the padding) has the bias as its
  pre-activation, without the products. Every window still folds its cells in row-major order
  and every feature is the same sum of products in the same order, so the values are those of
  one window at a time, to the bit.
- `pooled_window_table` and `gather_wheels` (`WheelPatchNet.footprint_logits`, the sparse pass,
  issue 32): only the windows that hold a non-blank cell, as a table, only the non-blank cells'
  features (the padding implicit) and only the features that can be non-zero on the map;
  each cell folded once per column lattice into a block (rows between two window-row edges),
  each block once per grid into its windows; then the per-wheel products of the 2 x 2
  combination summed per costmap cell. Equal to the dense pass within float rounding.

The loops are written for LLVM's vectoriser (measured on this project's 2-core AMD EPYC,
issue 32): arrays indexed by loop-invariant leading indices and a `range` over the channels
(a computed flat index keeps numba's negative-index fix-up in the loop, which stays scalar),
maxima by `np.maximum` (a ternary or a branch compiles to masked stores, 2-3 x slower), no
array views made per cell (measured slower: numba counts each view's references), channel
counts that are multiples of 8 (no scalar remainder).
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


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"})
def pooled_window_table(
    x: np.ndarray,
    mask: np.ndarray,
    pad: int,
    weight: np.ndarray,
    bias: np.ndarray,
    k: int,
    stride: int,
    windows: np.ndarray,
    emb_out: np.ndarray,
    index: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    live: np.ndarray,
) -> tuple[np.ndarray, int]:
    """The pooled wheel embeddings of several window grids of one map, as a table of the
    windows that hold a non-blank cell (the costmap's sparse pass), of the features that can
    be non-zero only.

    The map is `x` (C_in, H, W), where `mask` (H, W) uint8 is 1 only (a (0, 0) mask: all
    of it; elsewhere zero), zero-padded by `pad` cells on every side; grid p's windows are
    windows[p] = (row, col, rows, cols) in the padded frame, as for `pooled_windows`. A cell is
    blank where its C_in inputs are all zero (unobserved: the costmap reads C_n x known; and the
    padding): its features are relu(bias), and a window of blank cells only has the blank
    embedding e0 = [relu(bias), relu(bias)].

    Live features: the channels whose pre-activation can be above zero on a cell of the map
    (an upper bound over the box [lo, hi] (C_in,) of the inputs' ranges, which must hold 0,
    with a margin for rounding), in live[:n] (live (C,) int64). Every other channel is zero on
    every cell, and so are its max and mean on every window: only the live ones are
    computed. The inputs must be finite.

    emb_out (>= P R 2 C,) float32, R = max rows x max cols + 1, holds emb (P, R, 2 n) (its
    first P R 2 n values, row-major: the rows as long as the live channels need): emb[p, 0] =
    e0 and emb[p, 1 ..] the non-blank windows' embeddings in row-major order, the live
    channels' max in columns :n, their mean in n : 2 n; index (P, max rows, max cols) int32:
    the row of emb[p] that holds window (i, j) of grid p (0: blank). Returns ((P,) int64, the
    non-blank windows of each grid; n).

    Only the non-blank cells' features are computed and folded (a window's max and sum start
    from its blank cells' relu(bias), counted), so the sums run in another order than
    `pooled_windows`'s: equal within float rounding, not to the bit.
    """
    cin, h, w = x.shape
    c_all = weight.shape[1]
    n_grids = windows.shape[0]
    kk = k * k
    inv = np.float32(1.0 / kk)
    zero = np.float32(0.0)
    r_lo, r_hi = 1 << 62, 0
    c_lo, c_hi = 1 << 62, 0
    for p in range(n_grids):
        r_lo = min(r_lo, windows[p, 0])
        r_hi = max(r_hi, windows[p, 0] + stride * (windows[p, 2] - 1) + k)
        c_lo = min(c_lo, windows[p, 1])
        c_hi = max(c_hi, windows[p, 1] + stride * (windows[p, 3] - 1) + k)
    width = max(c_hi - c_lo, 0)
    # Pass 1: each row's non-blank cells (compacted without branches; columns in the frame
    # of c_lo).
    start = np.zeros(r_hi - r_lo + 1, np.int64)
    cells = np.empty((r_hi - r_lo) * min(width, w), np.int32)
    flag = np.zeros(w, np.int32)
    masked = mask.shape[0] > 0
    n_cells = 0
    for r in range(r_lo, r_hi):
        mr = r - pad
        start[r - r_lo] = n_cells
        if not 0 <= mr < h:
            continue
        qa, qb = max(c_lo, pad) - pad, min(c_hi, pad + w) - pad  # map columns read
        if cin == 3 and masked:
            hit = 0
            for mc in range(qa, qb):
                nonzero = (x[0, mr, mc] != zero) | (x[1, mr, mc] != zero) | (x[2, mr, mc] != zero)
                flag[mc] = nonzero & (mask[mr, mc] != 0)
                hit |= flag[mc]
            if hit == 0:  # a blank row (most rows off the observed band)
                continue
        elif cin == 3:
            for mc in range(qa, qb):
                flag[mc] = (x[0, mr, mc] != zero) | (x[1, mr, mc] != zero) | (x[2, mr, mc] != zero)
        else:
            for mc in range(qa, qb):
                flag[mc] = x[0, mr, mc] != zero
            for m in range(1, cin):
                for mc in range(qa, qb):
                    flag[mc] |= x[m, mr, mc] != zero
        if masked and cin != 3:
            for mc in range(qa, qb):
                flag[mc] &= mask[mr, mc]
        for mc in range(qa, qb):
            cells[n_cells] = mc + pad - c_lo
            n_cells += flag[mc]
    start[r_hi - r_lo] = n_cells
    # the live channels, their weights and biases
    n_live = 0
    for ch in range(c_all):
        bound = np.float64(bias[ch])
        scale = abs(np.float64(bias[ch]))
        for m in range(cin):
            wm = np.float64(weight[m, ch])
            bound += max(wm * lo[m], wm * hi[m])
            scale += abs(wm) * max(-np.float64(lo[m]), np.float64(hi[m]))
        if not bound <= -1e-5 * scale:
            live[n_live] = ch
            n_live += 1
    # rounded up to a multiple of 8 with dead channels (zero, so exact) for the loops here,
    # which then vectorise without a scalar remainder (21 live channels ran slower than 32);
    # only the n_true live ones are written out
    n_true = n_live
    for ch in range(c_all):
        if n_live % 8 == 0 or n_live == c_all:
            break
        dead = True
        for t in range(n_live):
            dead &= live[t] != ch
        if dead:
            live[n_live] = ch
            n_live += 1
    c = n_live
    r_emb = index.shape[1] * index.shape[2] + 1
    emb = emb_out[: n_grids * r_emb * 2 * n_true].reshape((n_grids, r_emb, 2 * n_true))
    wl = np.empty((cin, c), np.float32)
    bl = np.empty(c, np.float32)
    for t in range(c):
        bl[t] = bias[live[t]]
        for m in range(cin):
            wl[m, t] = weight[m, live[t]]
    ring = (k + stride - 1) // stride
    w_max = index.shape[2]
    # The cells are folded in two steps: into blocks, then the blocks into the windows. A
    # block is a run of rows between two consecutive window-row edges of any grid (so it lies
    # in every window row it meets) times one column window of a column lattice (the grids
    # whose windows start at the same columns modulo the stride share a lattice), so a cell
    # is folded once per lattice (not once per grid) and a block once per grid.
    n_lat = 0
    lat = np.empty(n_grids, np.int64)  # each grid's lattice
    lat_col = np.empty(n_grids, np.int64)  # each lattice's first column (frame of c_lo)
    for p in range(n_grids):
        lat[p] = -1
        for g in range(n_lat):
            if (windows[p, 1] - c_lo - lat_col[g]) % stride == 0:
                lat[p] = g
        if lat[p] < 0:
            lat[p] = n_lat
            lat_col[n_lat] = (windows[p, 1] - c_lo) % stride
            n_lat += 1
    n_pos = (c_hi - c_lo) // stride + 1  # column windows of a lattice
    edge = np.zeros(r_hi - r_lo + 1, np.bool_)  # rows where a window row starts or ends
    for p in range(n_grids):
        for i in range(windows[p, 2]):
            edge[windows[p, 0] + i * stride - r_lo] = True
            edge[windows[p, 0] + i * stride + k - r_lo] = True
    bmx = np.empty((n_lat, n_pos, c), np.float32)
    bsm = np.empty((n_lat, n_pos, c), np.float32)
    bcnt = np.zeros((n_lat, n_pos), np.int64)
    # Per grid and ring slot, each window's running max and sum and its non-blank cells
    # so far. (Written for the vectoriser: arrays indexed by loop-invariant leading indices
    # and a range over the channels, maxima by np.maximum; a computed flat index, or a
    # ternary max, compiles to scalar code or masked stores, several times slower.)
    mx = np.empty((n_grids, ring, w_max, c), np.float32)
    sm = np.empty((n_grids, ring, w_max, c), np.float32)
    cnt = np.zeros((n_grids, ring, w_max), np.int64)
    counts = np.zeros(n_grids, np.int64)
    rb = np.empty(c, np.float32)
    for ch in range(c):
        rb[ch] = np.maximum(bl[ch], zero)
    for p in range(n_grids):
        for ch in range(n_true):
            emb[p, 0, ch] = rb[ch]
            emb[p, 0, n_true + ch] = rb[ch]
    feat = np.empty((width, c), np.float32)  # this row's non-blank cells' features
    fused = n_lat == 1 and stride >= k and cin == 3
    pm = np.empty(c, np.float32)  # a pass's max and sum
    ps = np.empty(c, np.float32)
    # Pass 2: the features, folded into the blocks and the blocks into the windows.
    for r in range(r_lo, r_hi):
        if edge[r - r_lo]:  # a block starts (its sums set by its first cell)
            bcnt[:, :] = 0
        mr = r - pad
        row = cells[start[r - r_lo] : start[r + 1 - r_lo]]
        n_row = row.shape[0]
        if fused:
            # One lattice, windows apart, three inputs: each run of cells in one column
            # window straight into its block, the features computed in the fold, up to four
            # cells a pass (their max and sum in registers, one update of the block a pass).
            t = 0
            while t < n_row:
                d = row[t] - lat_col[0]
                b = d // stride
                if d < 0 or d - b * stride >= k:  # left of the lattice, or between windows
                    t += 1
                    continue
                q_end = lat_col[0] + b * stride + k
                u = t + 1
                while u < n_row and row[u] < q_end:
                    u += 1
                first = bcnt[0, b] == 0
                bcnt[0, b] += u - t
                v = t
                while v < u:
                    n_pass = min(u - v, 4)
                    m0 = row[v] + c_lo - pad
                    a0, a1, a2 = x[0, mr, m0], x[1, mr, m0], x[2, mr, m0]
                    m1 = row[min(v + 1, u - 1)] + c_lo - pad
                    b0, b1, b2 = x[0, mr, m1], x[1, mr, m1], x[2, mr, m1]
                    m2 = row[min(v + 2, u - 1)] + c_lo - pad
                    e0, e1, e2 = x[0, mr, m2], x[1, mr, m2], x[2, mr, m2]
                    m3 = row[min(v + 3, u - 1)] + c_lo - pad
                    g0, g1, g2 = x[0, mr, m3], x[1, mr, m3], x[2, mr, m3]
                    if n_pass == 4:
                        for ch in range(c):
                            w0, w1, w2, bc = wl[0, ch], wl[1, ch], wl[2, ch], bl[ch]
                            f0 = np.maximum(bc + w0 * a0 + w1 * a1 + w2 * a2, zero)
                            f1 = np.maximum(bc + w0 * b0 + w1 * b1 + w2 * b2, zero)
                            f2 = np.maximum(bc + w0 * e0 + w1 * e1 + w2 * e2, zero)
                            f3 = np.maximum(bc + w0 * g0 + w1 * g1 + w2 * g2, zero)
                            pm[ch] = np.maximum(np.maximum(f0, f1), np.maximum(f2, f3))
                            ps[ch] = (f0 + f1) + (f2 + f3)
                    elif n_pass == 3:
                        for ch in range(c):
                            w0, w1, w2, bc = wl[0, ch], wl[1, ch], wl[2, ch], bl[ch]
                            f0 = np.maximum(bc + w0 * a0 + w1 * a1 + w2 * a2, zero)
                            f1 = np.maximum(bc + w0 * b0 + w1 * b1 + w2 * b2, zero)
                            f2 = np.maximum(bc + w0 * e0 + w1 * e1 + w2 * e2, zero)
                            pm[ch] = np.maximum(np.maximum(f0, f1), f2)
                            ps[ch] = (f0 + f1) + f2
                    elif n_pass == 2:
                        for ch in range(c):
                            w0, w1, w2, bc = wl[0, ch], wl[1, ch], wl[2, ch], bl[ch]
                            f0 = np.maximum(bc + w0 * a0 + w1 * a1 + w2 * a2, zero)
                            f1 = np.maximum(bc + w0 * b0 + w1 * b1 + w2 * b2, zero)
                            pm[ch] = np.maximum(f0, f1)
                            ps[ch] = f0 + f1
                    else:
                        for ch in range(c):
                            f0 = np.maximum(
                                bl[ch] + wl[0, ch] * a0 + wl[1, ch] * a1 + wl[2, ch] * a2, zero
                            )
                            pm[ch] = f0
                            ps[ch] = f0
                    if first:
                        for ch in range(c):
                            bmx[0, b, ch] = pm[ch]
                            bsm[0, b, ch] = ps[ch]
                    else:
                        for ch in range(c):
                            bmx[0, b, ch] = np.maximum(bmx[0, b, ch], pm[ch])
                            bsm[0, b, ch] += ps[ch]
                    first = False
                    v += n_pass
                t = u
            n_row = 0  # folded
        for t in range(n_row):
            mc = row[t] + c_lo - pad
            if cin == 3:
                x0, x1, x2 = x[0, mr, mc], x[1, mr, mc], x[2, mr, mc]
                for ch in range(c):
                    feat[t, ch] = np.maximum(
                        bl[ch] + wl[0, ch] * x0 + wl[1, ch] * x1 + wl[2, ch] * x2, zero
                    )
            else:
                for ch in range(c):
                    feat[t, ch] = bl[ch]
                for m in range(cin):
                    xm = x[m, mr, mc]
                    for ch in range(c):
                        feat[t, ch] += wl[m, ch] * xm
                for ch in range(c):
                    feat[t, ch] = np.maximum(feat[t, ch], zero)
        # the row's cells into the blocks of each lattice
        for g in range(n_lat if n_row else 0):
            t = 0  # the row's first non-blank cell not left of column window b
            for b in range(n_pos):
                q0 = lat_col[g] + b * stride
                while t < n_row and row[t] < q0:
                    t += 1
                u = t
                if u < n_row and row[u] < q0 + k and bcnt[g, b] == 0:
                    for ch in range(c):  # the block's first cell sets its sums
                        bmx[g, b, ch] = feat[u, ch]
                        bsm[g, b, ch] = feat[u, ch]
                    u += 1
                while u + 1 < n_row and row[u + 1] < q0 + k:  # two cells a pass
                    for ch in range(c):
                        f0, f1 = feat[u, ch], feat[u + 1, ch]
                        bmx[g, b, ch] = np.maximum(bmx[g, b, ch], np.maximum(f0, f1))
                        bsm[g, b, ch] += f0 + f1
                    u += 2
                if u < n_row and row[u] < q0 + k:
                    for ch in range(c):
                        f = feat[u, ch]
                        bmx[g, b, ch] = np.maximum(bmx[g, b, ch], f)
                        bsm[g, b, ch] += f
                    u += 1
                bcnt[g, b] += u - t
        block_ends = edge[r + 1 - r_lo]
        for p in range(n_grids):
            row0, col0, rows, cols = windows[p, 0], windows[p, 1], windows[p, 2], windows[p, 3]
            dr = r - row0
            if dr < 0:
                continue
            g = lat[p]
            l0 = (col0 - c_lo - lat_col[g]) // stride
            i_first = max(0, (dr - k + stride) // stride)
            i_last = min(rows - 1, dr // stride)
            for i in range(i_first, i_last + 1):
                slot = i % ring
                if dr == i * stride:  # a window row starts (its sums set by its first block)
                    cnt[p, slot, :] = 0
                if block_ends:  # the block into the window row (it lies in it)
                    for j in range(cols):
                        n = bcnt[g, l0 + j]
                        if n == 0:
                            continue
                        if cnt[p, slot, j] == 0:
                            for ch in range(c):
                                mx[p, slot, j, ch] = bmx[g, l0 + j, ch]
                                sm[p, slot, j, ch] = bsm[g, l0 + j, ch]
                        else:
                            for ch in range(c):
                                mx[p, slot, j, ch] = np.maximum(
                                    mx[p, slot, j, ch], bmx[g, l0 + j, ch]
                                )
                                sm[p, slot, j, ch] += bsm[g, l0 + j, ch]
                        cnt[p, slot, j] += n
                if dr == i * stride + k - 1:  # the window row is complete
                    for j in range(cols):
                        n = cnt[p, slot, j]
                        if n == 0:
                            index[p, i, j] = 0
                            continue
                        t = counts[p] + 1
                        counts[p] = t
                        index[p, i, j] = t
                        blanks = np.float32(kk - n)
                        if n < kk:
                            for ch in range(n_true):
                                emb[p, t, ch] = np.maximum(mx[p, slot, j, ch], rb[ch])
                        else:
                            for ch in range(n_true):
                                emb[p, t, ch] = mx[p, slot, j, ch]
                        for ch in range(n_true):
                            emb[p, t, n_true + ch] = (sm[p, slot, j, ch] + blanks * rb[ch]) * inv
    return counts, n_true


@numba.njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"})
def gather_wheels(
    index: np.ndarray,
    table: np.ndarray,
    wheels: np.ndarray,
    bias: np.ndarray,
    hc: int,
    wc: int,
    z: np.ndarray,
    active: np.ndarray,
) -> int:
    """relu(bias + the sum of the four wheels' rows of `table`) of the costmap cells that
    read a non-blank window: the 2 x 2 combination's first layer from per-wheel products.

    index (P, rows, cols) int32: per grid, the row of emb (`pooled_window_table`) of each
    window (0: blank); wheel q of costmap cell (i, j) is wheels[q] = (p, kr, kc, row0): the
    window (kr + i, kc + j) of grid p, whose products with the wheel's weights are in
    table[row0 + t] (R, D) for its emb row t. z (>= hc * wc + 1, D) gets the cells with a
    non-blank wheel window, in row-major order, and after them the cells whose windows are
    all blank; active (hc * wc,) int64 their flat indices. Returns their number.
    """
    d = bias.shape[0]
    zero = np.float32(0.0)
    p0, i0, j0, a0 = wheels[0, 0], wheels[0, 1], wheels[0, 2], wheels[0, 3]
    p1, i1, j1, a1 = wheels[1, 0], wheels[1, 1], wheels[1, 2], wheels[1, 3]
    p2, i2, j2, a2 = wheels[2, 0], wheels[2, 1], wheels[2, 2], wheels[2, 3]
    p3, i3, j3, a3 = wheels[3, 0], wheels[3, 1], wheels[3, 2], wheels[3, 3]
    n = 0
    for i in range(hc):
        for j in range(wc):
            t0, t1 = index[p0, i0 + i, j0 + j], index[p1, i1 + i, j1 + j]
            t2, t3 = index[p2, i2 + i, j2 + j], index[p3, i3 + i, j3 + j]
            if t0 == 0 and t1 == 0 and t2 == 0 and t3 == 0:
                continue
            r0, r1, r2, r3 = a0 + t0, a1 + t1, a2 + t2, a3 + t3
            for ch in range(d):
                v = bias[ch] + table[r0, ch] + table[r1, ch] + table[r2, ch] + table[r3, ch]
                z[n, ch] = np.maximum(v, zero)
            active[n] = i * wc + j
            n += 1
    for ch in range(d):  # the blank footprint
        v = bias[ch] + table[a0, ch] + table[a1, ch] + table[a2, ch] + table[a3, ch]
        z[n, ch] = np.maximum(v, zero)
    return n


__all__ = ["gather_wheels", "pooled_window_table", "pooled_windows"]
