"""Numba kernels of RRTx (Otte & Frazzoli, IJRR 2016): growth, rewiring, the queue, updates.

The graph lives in the arrays of a `Graph` (a NamedTuple, so numba passes it as one argument).
Node 0 is the goal, the tree's root; g is the cost-to-goal through the tree, lmc the one-step
lookahead. Edge costs are symmetric (the functional integrates the same cells both ways), so each
node keeps one neighbour list and each edge is stored at both ends, with flags saying how it may
be used (see `F_*`). Names follow the paper's procedures (`rewire_neighbors` is rewireNeighbors,
`propagate_descendants` propogateDescendants, `verify_queue` verrifyQueue ...).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from arte.planning._field_kernels import segment_cost

F_ORIG = np.uint8(1)
"""The edge is in this node's original neighbour set N0 (made when this node was inserted);
original neighbours are never culled."""
F_OUT = np.uint8(2)
"""This node may take the neighbour as its parent (the neighbour is in N+(v))."""
F_IN = np.uint8(4)
"""The neighbour may take this node as its parent (the neighbour is in N−(v))."""

# meta slots
M_N, M_HEAP, M_BOT, M_DROPS, M_ORPH, M_MAXDEG, M_DROPS_TOTAL = 0, 1, 2, 3, 4, 5, 6
# param slots
P_OX, P_OY, P_RES, P_BS, P_GAMMA, P_DELTA, P_EPS, P_BIAS, P_XW, P_YH, P_INFORMED = range(11)
P_SIZE = 11

INF = math.inf


class Graph(NamedTuple):
    """The RRTx graph. cap nodes, K neighbour slots per node.

    x, y, g, lmc: (cap,) float64. parent, child, sib_next, sib_prev (the children as an intrusive
    doubly linked list), bucket_next: (cap,) int32. orphan: (cap,) uint8 (V_T^c). bucket_head:
    (BR, BC) int32 heads of the node buckets (square buckets of side ≥ δ). nbr, nmir (the index of
    this node in the neighbour's list): (cap, K) int32; ncost: (cap, K) float64; nflag: (cap, K)
    uint8; ncount: (cap,) int32. heap, hpos: (cap,) int32 (an indexed binary heap keyed
    (min(g, lmc), g); hpos −1: not queued). ostack: (cap,) int32 the orphans. scratch: (cap,) int32.
    meta: int64 counters (M_*).
    """

    x: np.ndarray
    y: np.ndarray
    g: np.ndarray
    lmc: np.ndarray
    parent: np.ndarray
    child: np.ndarray
    sib_next: np.ndarray
    sib_prev: np.ndarray
    bucket_next: np.ndarray
    orphan: np.ndarray
    bucket_head: np.ndarray
    nbr: np.ndarray
    nmir: np.ndarray
    ncost: np.ndarray
    nflag: np.ndarray
    ncount: np.ndarray
    heap: np.ndarray
    hpos: np.ndarray
    ostack: np.ndarray
    scratch: np.ndarray
    meta: np.ndarray


# ---------------------------------------------------------------- the queue


@numba.njit(cache=True, nogil=True)
def _less(gr: Graph, a: int, b: int) -> bool:
    ka = min(gr.g[a], gr.lmc[a])
    kb = min(gr.g[b], gr.lmc[b])
    if ka < kb:
        return True
    if ka > kb:
        return False
    return gr.g[a] < gr.g[b]


@numba.njit(cache=True, nogil=True)
def _swap(gr: Graph, i: int, j: int) -> None:
    a = gr.heap[i]
    b = gr.heap[j]
    gr.heap[i] = b
    gr.heap[j] = a
    gr.hpos[b] = i
    gr.hpos[a] = j


@numba.njit(cache=True, nogil=True)
def _sift_up(gr: Graph, i: int) -> None:
    while i > 0:
        p = (i - 1) >> 1
        if _less(gr, gr.heap[i], gr.heap[p]):
            _swap(gr, i, p)
            i = p
        else:
            break


@numba.njit(cache=True, nogil=True)
def _sift_down(gr: Graph, i: int) -> None:
    n = gr.meta[M_HEAP]
    while True:
        a = 2 * i + 1
        if a >= n:
            break
        b = a + 1
        m = b if b < n and _less(gr, gr.heap[b], gr.heap[a]) else a
        if _less(gr, gr.heap[m], gr.heap[i]):
            _swap(gr, i, m)
            i = m
        else:
            break


@numba.njit(cache=True, nogil=True)
def verify_queue(gr: Graph, v: int) -> None:
    """verrifyQueue: insert v, or restore its place after its key changed."""
    i = gr.hpos[v]
    if i < 0:
        n = gr.meta[M_HEAP]
        gr.heap[n] = v
        gr.hpos[v] = n
        gr.meta[M_HEAP] = n + 1
        _sift_up(gr, n)
    else:
        _sift_up(gr, i)
        _sift_down(gr, gr.hpos[v])


@numba.njit(cache=True, nogil=True)
def queue_remove(gr: Graph, v: int) -> None:
    i = gr.hpos[v]
    if i < 0:
        return
    last = gr.meta[M_HEAP] - 1
    if i != last:
        _swap(gr, i, last)
    gr.meta[M_HEAP] = last
    gr.hpos[v] = -1
    if i != last:
        e = gr.heap[i]
        _sift_up(gr, i)
        _sift_down(gr, gr.hpos[e])


@numba.njit(cache=True, nogil=True)
def _pop(gr: Graph) -> int:
    v = gr.heap[0]
    queue_remove(gr, v)
    return v


# ---------------------------------------------------------------- tree and buckets


@numba.njit(cache=True, nogil=True)
def _detach(gr: Graph, v: int) -> None:
    p = gr.parent[v]
    if p < 0:
        return
    a = gr.sib_prev[v]
    b = gr.sib_next[v]
    if a >= 0:
        gr.sib_next[a] = b
    else:
        gr.child[p] = b
    if b >= 0:
        gr.sib_prev[b] = a
    gr.sib_prev[v] = -1
    gr.sib_next[v] = -1
    gr.parent[v] = -1


@numba.njit(cache=True, nogil=True)
def make_parent_of(gr: Graph, p: int, v: int) -> None:
    """makeParentOf: v's parent becomes p (v leaves its old parent's children)."""
    if gr.parent[v] == p:
        return
    _detach(gr, v)
    gr.parent[v] = p
    h = gr.child[p]
    gr.sib_next[v] = h
    gr.sib_prev[v] = -1
    if h >= 0:
        gr.sib_prev[h] = v
    gr.child[p] = v


@numba.njit(cache=True, nogil=True)
def _bucket(gr: Graph, prm: np.ndarray, x: float, y: float) -> tuple[int, int]:
    br, bc = gr.bucket_head.shape
    c = int((x - prm[P_OX]) / prm[P_BS])
    r = int((y - prm[P_OY]) / prm[P_BS])
    return min(max(r, 0), br - 1), min(max(c, 0), bc - 1)


@numba.njit(cache=True, nogil=True)
def add_node(gr: Graph, prm: np.ndarray, x: float, y: float) -> int:
    v = gr.meta[M_N]
    gr.meta[M_N] = v + 1
    gr.x[v] = x
    gr.y[v] = y
    gr.g[v] = INF
    gr.lmc[v] = INF
    gr.parent[v] = -1
    gr.child[v] = -1
    gr.sib_next[v] = -1
    gr.sib_prev[v] = -1
    gr.orphan[v] = 0
    gr.ncount[v] = 0
    gr.hpos[v] = -1
    r, c = _bucket(gr, prm, x, y)
    gr.bucket_next[v] = gr.bucket_head[r, c]
    gr.bucket_head[r, c] = v
    return v


@numba.njit(cache=True, nogil=True)
def near(gr: Graph, prm: np.ndarray, x: float, y: float, radius: float, out: np.ndarray) -> int:
    """The nodes within `radius` (≤ the bucket side) of (x, y) into `out`; returns how many."""
    br, bc = gr.bucket_head.shape
    r0, c0 = _bucket(gr, prm, x, y)
    r2 = radius * radius
    k = 0
    for r in range(max(r0 - 1, 0), min(r0 + 2, br)):
        for c in range(max(c0 - 1, 0), min(c0 + 2, bc)):
            v = gr.bucket_head[r, c]
            while v >= 0:
                dx = gr.x[v] - x
                dy = gr.y[v] - y
                if dx * dx + dy * dy <= r2:
                    out[k] = v
                    k += 1
                v = gr.bucket_next[v]
    return k


@numba.njit(cache=True, nogil=True)
def nearest(gr: Graph, prm: np.ndarray, x: float, y: float) -> int:
    """The nearest node: rings of buckets outwards until no closer node can remain."""
    br, bc = gr.bucket_head.shape
    r0, c0 = _bucket(gr, prm, x, y)
    best = -1
    bd = INF
    bs = prm[P_BS]
    for ring in range(max(br, bc) + 1):
        if best >= 0 and (ring - 1) * bs > math.sqrt(bd):
            break
        for r in range(r0 - ring, r0 + ring + 1):
            if r < 0 or r >= br:
                continue
            edge_row = r == r0 - ring or r == r0 + ring
            step = 1 if edge_row else 2 * ring
            c = c0 - ring
            while c <= c0 + ring:
                if 0 <= c < bc:
                    v = gr.bucket_head[r, c]
                    while v >= 0:
                        dx = gr.x[v] - x
                        dy = gr.y[v] - y
                        d = dx * dx + dy * dy
                        if d < bd:
                            bd = d
                            best = v
                        v = gr.bucket_next[v]
                c += step if step > 0 else 1
    return best


@numba.njit(cache=True, nogil=True)
def ball_radius(prm: np.ndarray, n: int) -> float:
    """shrinkingBallRadius: min(γ (log n / n)^(1/2), δ)."""
    if n < 2:
        return prm[P_DELTA]
    return min(prm[P_GAMMA] * math.sqrt(math.log(n) / n), prm[P_DELTA])


# ---------------------------------------------------------------- RRTx procedures


@numba.njit(cache=True, nogil=True)
def cull_neighbors(gr: Graph, v: int, r: float) -> None:
    """cullNeighbors: v stops using running neighbours farther than r (not its parent) as parents.

    The edge stays for notifications the other way (v still tells them when its cost changes)."""
    r2 = r * r
    for k in range(gr.ncount[v]):
        f = gr.nflag[v, k]
        if (f & F_ORIG) or not (f & F_OUT):
            continue
        u = gr.nbr[v, k]
        if u == gr.parent[v]:
            continue
        dx = gr.x[u] - gr.x[v]
        dy = gr.y[u] - gr.y[v]
        if dx * dx + dy * dy > r2:
            gr.nflag[v, k] = f & ~F_OUT
            m = gr.nmir[v, k]
            gr.nflag[u, m] = gr.nflag[u, m] & ~F_IN


@numba.njit(cache=True, nogil=True)
def update_lmc(gr: Graph, v: int, r: float) -> None:
    """updateLMC: the best parent among v's out-neighbours (not orphans, not v's children)."""
    if v == 0:
        return
    cull_neighbors(gr, v, r)
    best = gr.lmc[v]
    bp = -1
    for k in range(gr.ncount[v]):
        if not (gr.nflag[v, k] & F_OUT):
            continue
        u = gr.nbr[v, k]
        if gr.orphan[u] or gr.parent[u] == v:
            continue
        c = gr.ncost[v, k] + gr.lmc[u]
        if c < best:
            best = c
            bp = u
    if bp >= 0:
        gr.lmc[v] = best
        make_parent_of(gr, bp, v)


@numba.njit(cache=True, nogil=True)
def rewire_neighbors(gr: Graph, v: int, r: float, eps: float) -> None:
    """rewireNeighbors: offer v (whose cost fell by more than ε) to its in-neighbours."""
    if not (gr.g[v] - gr.lmc[v] > eps):
        return
    cull_neighbors(gr, v, r)
    pv = gr.parent[v]
    lv = gr.lmc[v]
    for k in range(gr.ncount[v]):
        if not (gr.nflag[v, k] & F_IN):
            continue
        u = gr.nbr[v, k]
        if u == pv or u == 0 or gr.orphan[u]:
            continue
        c = gr.ncost[v, k] + lv
        if gr.lmc[u] > c:
            gr.lmc[u] = c
            make_parent_of(gr, v, u)
            if gr.g[u] - gr.lmc[u] > eps:
                verify_queue(gr, u)


@numba.njit(cache=True, nogil=True)
def reduce_inconsistency(gr: Graph, r: float, eps: float) -> int:
    """reduceInconsistency: pop until the robot's node is consistent and ahead of the queue
    (the whole queue when no robot node is set). Returns the number of pops."""
    pops = 0
    while gr.meta[M_HEAP] > 0:
        b = gr.meta[M_BOT]
        if b >= 0:
            top = gr.heap[0]
            if not (_less(gr, top, b) or gr.lmc[b] != gr.g[b] or gr.g[b] == INF or gr.hpos[b] >= 0):
                break
        v = _pop(gr)
        pops += 1
        if gr.g[v] - gr.lmc[v] > eps:
            update_lmc(gr, v, r)
            rewire_neighbors(gr, v, r, eps)
        gr.g[v] = gr.lmc[v]
    return pops


@numba.njit(cache=True, nogil=True)
def verify_orphan(gr: Graph, v: int) -> None:
    """verrifyOrphan: v joins V_T^c (and leaves the queue)."""
    if gr.orphan[v]:
        return
    queue_remove(gr, v)
    gr.orphan[v] = 1
    n = gr.meta[M_ORPH]
    gr.ostack[n] = v
    gr.meta[M_ORPH] = n + 1


@numba.njit(cache=True, nogil=True)
def propagate_descendants(gr: Graph) -> int:
    """propogateDescendants: every descendant of an orphan is an orphan; their out-neighbours
    and parents get g = inf (queued, so they rewire into the orphans); then the orphans' costs
    become inf and they leave the tree. Returns the number of orphans."""
    i = 0
    while i < gr.meta[M_ORPH]:
        v = gr.ostack[i]
        c = gr.child[v]
        while c >= 0:
            if not gr.orphan[c]:
                queue_remove(gr, c)
                gr.orphan[c] = 1
                n = gr.meta[M_ORPH]
                gr.ostack[n] = c
                gr.meta[M_ORPH] = n + 1
            c = gr.sib_next[c]
        i += 1
    n = gr.meta[M_ORPH]
    for i in range(n):
        v = gr.ostack[i]
        for k in range(gr.ncount[v]):
            if not (gr.nflag[v, k] & F_OUT):
                continue
            u = gr.nbr[v, k]
            if gr.orphan[u]:
                continue
            gr.g[u] = INF  # the goal too: popped, it keeps lmc = 0 and rewires
            verify_queue(gr, u)
        p = gr.parent[v]
        if p >= 0 and not gr.orphan[p]:
            gr.g[p] = INF
            verify_queue(gr, p)
    for i in range(n):
        v = gr.ostack[i]
        gr.g[v] = INF
        gr.lmc[v] = INF
        _detach(gr, v)
    for i in range(n):
        gr.orphan[gr.ostack[i]] = 0
    gr.meta[M_ORPH] = 0
    return n


@numba.njit(cache=True, nogil=True)
def _add_edge(gr: Graph, v: int, u: int, c: float) -> bool:
    """Store the edge v–u (v is the new node: original for v, running for u)."""
    kk = gr.nbr.shape[1]
    kv = gr.ncount[v]
    ku = gr.ncount[u]
    if kv >= kk or ku >= kk:
        gr.meta[M_DROPS] += 1
        gr.meta[M_DROPS_TOTAL] += 1
        return False
    gr.nbr[v, kv] = u
    gr.nbr[u, ku] = v
    gr.nmir[v, kv] = ku
    gr.nmir[u, ku] = kv
    gr.ncost[v, kv] = c
    gr.ncost[u, ku] = c
    gr.nflag[v, kv] = F_ORIG | F_OUT | F_IN
    gr.nflag[u, ku] = F_OUT | F_IN
    gr.ncount[v] = kv + 1
    gr.ncount[u] = ku + 1
    deg = max(kv, ku) + 1
    if deg > gr.meta[M_MAXDEG]:
        gr.meta[M_MAXDEG] = deg
    return True


@numba.njit(cache=True, nogil=True)
def grow(
    gr: Graph,
    unit: np.ndarray,
    prm: np.ndarray,
    rnd: np.ndarray,
    robot_x: float,
    robot_y: float,
    c_best: float,
    costs: np.ndarray,
) -> int:
    """The RRTx main loop's sampling part for rnd.shape[0] samples; returns the nodes added.

    rnd (B, 4) uniforms in [0, 1): the bias draw, two coordinates, the informed draw. A sample
    is the robot's position with probability P_BIAS; else, when c_best is finite and the
    ellipse with foci robot and goal and major axis c_best is smaller than the map, uniform in
    it with probability P_INFORMED; else uniform over the map.
    It is saturated to the ball radius towards its nearest node (so the nearest is in the ball),
    extended (findParent over the ball, neighbour lists), rewired, and the queue reduced.
    `costs` is (cap,) float64 scratch.
    """
    res = prm[P_RES]
    ox = prm[P_OX]
    oy = prm[P_OY]
    eps = prm[P_EPS]
    cap = gr.x.shape[0]
    added = 0
    gx = gr.x[0]
    gy = gr.y[0]
    fdist = math.hypot(robot_x - gx, robot_y - gy)
    use_ell = c_best < INF and c_best > fdist
    a = b = cx = cy = 0.0
    ct = 1.0
    st = 0.0
    if use_ell:
        a = 0.5 * c_best
        b = math.sqrt(max(a * a - 0.25 * fdist * fdist, 0.0))
        if math.pi * a * b >= prm[P_XW] * prm[P_YH]:
            use_ell = False
        cx = 0.5 * (robot_x + gx)
        cy = 0.5 * (robot_y + gy)
        th = math.atan2(gy - robot_y, gx - robot_x)
        ct = math.cos(th)
        st = math.sin(th)
    for s in range(rnd.shape[0]):
        n = gr.meta[M_N]
        if n + 1 >= cap:
            break
        if rnd[s, 0] < prm[P_BIAS]:
            x = robot_x
            y = robot_y
        elif use_ell and rnd[s, 3] < prm[P_INFORMED]:
            rr = math.sqrt(rnd[s, 1])
            ang = 2.0 * math.pi * rnd[s, 2]
            ex = a * rr * math.cos(ang)
            ey = b * rr * math.sin(ang)
            x = cx + ct * ex - st * ey
            y = cy + st * ex + ct * ey
        else:
            x = ox + rnd[s, 1] * prm[P_XW]
            y = oy + rnd[s, 2] * prm[P_YH]
        if not (ox <= x < ox + prm[P_XW] and oy <= y < oy + prm[P_YH]):
            continue
        r = ball_radius(prm, n + 1)
        u0 = nearest(gr, prm, x, y)
        d = math.hypot(x - gr.x[u0], y - gr.y[u0])
        if d < 1e-9:
            continue
        if d > r:
            f = 0.999 * r / d
            x = gr.x[u0] + (x - gr.x[u0]) * f
            y = gr.y[u0] + (y - gr.y[u0]) * f
        j = int((x - ox) / res)
        i = int((y - oy) / res)
        if not (0 <= i < unit.shape[0] and 0 <= j < unit.shape[1]) or not unit[i, j] < INF:
            continue
        # extend: findParent over the ball
        m = near(gr, prm, x, y, r, gr.scratch)
        best = INF
        bp = -1
        bk = -1
        for k in range(m):
            u = gr.scratch[k]
            c = segment_cost(unit, ox, oy, res, x, y, gr.x[u], gr.y[u])
            costs[k] = c
            t = c + gr.lmc[u]
            if t < best:
                best = t
                bp = u
                bk = k
        if bp < 0 or gr.ncount[bp] >= gr.nbr.shape[1]:
            if bp >= 0:
                gr.meta[M_DROPS] += 1
                gr.meta[M_DROPS_TOTAL] += 1
            continue
        v = add_node(gr, prm, x, y)
        added += 1
        gr.lmc[v] = best
        make_parent_of(gr, bp, v)
        _add_edge(gr, v, bp, costs[bk])  # the parent edge first: it always fits
        for k in range(m):
            if gr.scratch[k] != bp:
                _add_edge(gr, v, gr.scratch[k], costs[k])
        rewire_neighbors(gr, v, r, eps)
        gr.g[v] = gr.lmc[v]
        reduce_inconsistency(gr, r, eps)
    return added


@numba.njit(cache=True, nogil=True)
def robot_entry(
    gr: Graph, unit: np.ndarray, prm: np.ndarray, x: float, y: float, radius: float
) -> tuple[int, float]:
    """updatePathRobot's choice: the node u within `radius` minimising segment cost + lmc(u)."""
    m = near(gr, prm, x, y, radius, gr.scratch)
    best = INF
    bp = -1
    for k in range(m):
        u = gr.scratch[k]
        if not gr.lmc[u] < INF:
            continue
        c = segment_cost(unit, prm[P_OX], prm[P_OY], prm[P_RES], x, y, gr.x[u], gr.y[u])
        t = c + gr.lmc[u]
        if t < best:
            best = t
            bp = u
    return bp, best


@numba.njit(cache=True, nogil=True)
def update_edges(
    gr: Graph, unit: np.ndarray, prm: np.ndarray, marked: np.ndarray, mark: np.ndarray
) -> tuple[int, int, int, int, int]:
    """updateObstacles for a new field: re-cost the edges that may touch a changed cell.

    marked (BR, BC) uint8: the buckets within one bucket of a changed cell (every edge touching a
    changed cell has both ends there, edges being no longer than the bucket side). mark (cap,)
    uint8 scratch, zero on entry and exit. A rise on a tree edge orphans the child (then
    propogateDescendants); a fall makes both ends updateLMC and queue if inconsistent. Then the
    robot's node is queued and reduceInconsistency runs. Returns (edges re-costed, raised,
    lowered, orphans, queue pops).
    """
    ox = prm[P_OX]
    oy = prm[P_OY]
    res = prm[P_RES]
    eps = prm[P_EPS]
    br, bc = marked.shape
    n_re = 0
    n_up = 0
    n_dn = 0
    nd = 0
    low = gr.scratch
    for rr in range(br):
        for cc in range(bc):
            if not marked[rr, cc]:
                continue
            v = gr.bucket_head[rr, cc]
            while v >= 0:
                for k in range(gr.ncount[v]):
                    u = gr.nbr[v, k]
                    if u < v:
                        continue
                    old = gr.ncost[v, k]
                    new = segment_cost(unit, ox, oy, res, gr.x[v], gr.y[v], gr.x[u], gr.y[u])
                    n_re += 1
                    if new == old:
                        continue
                    gr.ncost[v, k] = new
                    gr.ncost[u, gr.nmir[v, k]] = new
                    if new > old:
                        n_up += 1
                        if gr.parent[v] == u:
                            verify_orphan(gr, v)
                        if gr.parent[u] == v:
                            verify_orphan(gr, u)
                    else:
                        n_dn += 1
                        if not mark[v]:
                            mark[v] = 1
                            low[nd] = v
                            nd += 1
                        if not mark[u]:
                            mark[u] = 1
                            low[nd] = u
                            nd += 1
                v = gr.bucket_next[v]
    n = gr.meta[M_N]
    r = ball_radius(prm, n)
    n_orph = propagate_descendants(gr)
    for i in range(nd):
        v = low[i]
        mark[v] = 0
        update_lmc(gr, v, r)
        if gr.lmc[v] != gr.g[v]:
            verify_queue(gr, v)
    b = gr.meta[M_BOT]
    if b >= 0:
        verify_queue(gr, b)
    pops = reduce_inconsistency(gr, r, eps)
    return n_re, n_up, n_dn, n_orph, pops
