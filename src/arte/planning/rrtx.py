"""RRTx (Otte & Frazzoli, "RRTX: Asymptotically optimal single-query sampling-based motion
planning with quick replanning", IJRR 2016) on a costmap.

The tree is rooted at the goal and grows backwards; each node keeps g (cost-to-goal through the
tree) and lmc (one-step lookahead), and the queue keyed (min(g, lmc), g) restores ε-consistency
after a change, as far as the robot's node needs (the rewiring cascade). Edge cost is the shared
functional (`arte.planning.field.path_cost`). The hot loops are numba kernels
(`_rrtx_kernels`); this class holds their arrays and returns plain numpy arrays.

What of the paper is here, and what is simplified, is in docs/planning.md.
"""

from __future__ import annotations

import math
import time

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.types import F64
from arte.planning import _rrtx_kernels as K
from arte.planning.field import CostField, PlannerConfig, path_cost
from arte.planning.grid import grid_path

_BATCH = 256
_DEFAULT_SAMPLES = 5000
SEED_FACTOR = 4
"""The warm start's coarse grid: blocks of SEED_FACTOR × SEED_FACTOR cells (0.4 m at 0.1 m)."""
SEED_VALID = (0.5, 0.0)
"""One seed per entry: a coarse block is valid when more than this fraction of its cells are
(0.5 may close a narrow gap, 0 may open a thin wall; the tree takes the better)."""
SEED_SPACING_M = 0.5
"""The warm start inserts a node every SEED_SPACING_M along the coarse path."""
SEED_FRACTION = 0.5
"""Of the warm start's remaining samples, this fraction is drawn in a tube around the coarse
path, the rest as usual (uniform, robot bias, informed)."""
SEED_TUBE_M = 1.0
"""σ of the tube's lateral offset (metres), a normal draw across the coarse path."""
_MAX_NEIGHBOURS = 256
"""Neighbour slots per node at most; edges beyond are not stored (counted in `dropped_edges`)."""


def _empty_graph(cap: int, k: int, buckets: tuple[int, int]) -> K.Graph:
    i32 = np.int32
    return K.Graph(
        x=np.zeros(cap),
        y=np.zeros(cap),
        g=np.full(cap, np.inf),
        lmc=np.full(cap, np.inf),
        parent=np.full(cap, -1, i32),
        child=np.full(cap, -1, i32),
        sib_next=np.full(cap, -1, i32),
        sib_prev=np.full(cap, -1, i32),
        bucket_next=np.full(cap, -1, i32),
        orphan=np.zeros(cap, np.uint8),
        bucket_head=np.full(buckets, -1, i32),
        nbr=np.zeros((cap, k), i32),
        nmir=np.zeros((cap, k), i32),
        ncost=np.zeros((cap, k)),
        nflag=np.zeros((cap, k), np.uint8),
        ncount=np.zeros(cap, i32),
        heap=np.zeros(cap, i32),
        hpos=np.full(cap, -1, i32),
        ostack=np.zeros(cap, i32),
        scratch=np.zeros(cap, i32),
        meta=np.zeros(8, np.int64),
    )


def _resized(gr: K.Graph, cap: int, k: int) -> K.Graph:
    """A copy of `gr` with room for `cap` nodes and `k` neighbours each."""
    out = _empty_graph(cap, k, gr.bucket_head.shape)
    n = int(gr.meta[K.M_N])
    k0 = gr.nbr.shape[1]
    for name in out._fields:
        a, b = getattr(gr, name), getattr(out, name)
        if name in ("bucket_head", "meta"):
            b[...] = a
        elif name == "heap":
            b[: int(gr.meta[K.M_HEAP])] = a[: int(gr.meta[K.M_HEAP])]
        elif a.ndim == 2:
            b[:n, :k0] = a[:n]
        else:
            b[:n] = a[:n]
    return out


def coarse_seed_path(
    field: CostField,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    factor: int | None = None,
    valid: float = 0.5,
) -> F64:
    """A cheap seed for the first solve: the 8-connected grid optimum (`grid_path`) on a grid
    coarsened `factor` times (default `SEED_FACTOR`), (N, 2) world points from start to goal;
    (0, 2) if none.

    A coarse block's integrand is the mean of its valid cells; a block is valid when more than
    the fraction `valid` of its cells are (0.5: a gap narrower than a block may close; 0: a
    block is valid when any cell is, so a thin wall may open). The seed is a hint: the tree
    checks every edge on the full field. The start's and goal's blocks are always valid."""
    factor = SEED_FACTOR if factor is None else factor
    if factor < 1:
        raise ConfigError(f"factor must be ≥ 1, got {factor}")
    if not 0.0 <= valid < 1.0:
        raise ConfigError(f"valid must be in [0, 1), got {valid}")
    spec = field.spec
    h, w = spec.shape
    hc, wc = -(-h // factor), -(-w // factor)
    pad = np.full((hc * factor, wc * factor), np.inf)
    pad[:h, :w] = field.unit
    blocks = pad.reshape(hc, factor, wc, factor).swapaxes(1, 2).reshape(hc, wc, -1)
    ok = np.isfinite(blocks)
    n_ok = ok.sum(axis=2)
    weight = field.weight if field.weight > 0 else 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n_ok > 0, np.where(ok, blocks, 0.0).sum(axis=2) / n_ok, 1.0 + weight)
    cspec = type(spec)(spec.resolution_m * factor, (hc, wc), spec.origin_xy)
    unit = np.where(n_ok > valid * factor * factor, mean, np.inf)
    for r, c in cspec.world_to_index(np.array([start_xy, goal_xy], dtype=np.float64)):
        if 0 <= r < hc and 0 <= c < wc:
            unit[r, c] = mean[r, c]
    coarse = CostField(cspec, field.weight, (unit - 1.0) / weight, unit)
    try:
        ref = grid_path(coarse, start_xy, goal_xy)
    except InputError:
        return np.zeros((0, 2))
    if not len(ref.path):
        return np.zeros((0, 2))
    pts = np.vstack([np.asarray(start_xy), ref.path[1:-1], np.asarray(goal_xy)])
    return np.asarray(pts, dtype=np.float64)


def _resample(poly: F64, spacing: float) -> F64:
    """Points every `spacing` along a polyline (its ends included)."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        return poly[:1].copy()
    s = np.linspace(0.0, arc[-1], max(2, int(math.ceil(arc[-1] / spacing)) + 1))
    return np.stack([np.interp(s, arc, poly[:, 0]), np.interp(s, arc, poly[:, 1])], axis=1)


class RRTx:
    """RRTx on a `Costmap`, rooted at `goal_xy`.

    Typical use: `plan(start_xy, time_budget_s=1.0)`, then each cycle `update_costmap(new)`
    and `set_robot(xy)`, reading `path()`. Deterministic given `seed` for a given sample count.

    Args:
        costmap: the costmap to plan on (its grid is kept: later costmaps must share it).
        goal_xy: the goal (x, y), metres; InputError if off the map or on an invalid cell.
        config: the functional and the RRTx parameters.
        seed: seed of the sampler.
    """

    def __init__(
        self,
        costmap: Costmap,
        goal_xy: tuple[float, float],
        config: PlannerConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config or PlannerConfig()
        self.field = CostField.from_costmap(costmap, self.config)
        spec = self.field.spec
        self.goal_xy = self.field.check_point("goal", goal_xy)
        self._rng = np.random.default_rng(seed)
        cfg = self.config
        bs = max(cfg.steer_m, cfg.robot_radius_m)
        w_m, h_m = spec.size_m
        buckets = (max(1, math.ceil(h_m / bs)), max(1, math.ceil(w_m / bs)))
        free = float(np.isfinite(self.field.cost).mean()) * w_m * h_m
        gamma = cfg.gamma_scale * math.sqrt(3.0 * max(free, spec.resolution_m**2) / math.pi)
        prm = np.zeros(K.P_SIZE)
        prm[K.P_OX], prm[K.P_OY] = spec.origin_xy
        prm[K.P_RES] = spec.resolution_m
        prm[K.P_BS] = bs
        prm[K.P_GAMMA] = gamma
        prm[K.P_DELTA] = cfg.steer_m
        prm[K.P_EPS] = cfg.epsilon
        prm[K.P_BIAS] = cfg.robot_bias
        prm[K.P_INFORMED] = cfg.informed_fraction
        prm[K.P_XW], prm[K.P_YH] = w_m, h_m
        self._prm = prm
        self._g = _empty_graph(1024, 64, buckets)
        self._costs = np.zeros(1024)
        self._mark = np.zeros(1024, np.uint8)
        v = K.add_node(self._g, prm, *self.goal_xy)
        self._g.g[v] = 0.0
        self._g.lmc[v] = 0.0
        self._g.meta[K.M_BOT] = -1
        self._robot: tuple[float, float] | None = None
        self._robot_cost = math.inf
        self._seeds: list[F64] = []
        self.samples = 0

    # ------------------------------------------------------------ state

    @property
    def n_nodes(self) -> int:
        """Nodes in the graph (the goal included)."""
        return int(self._g.meta[K.M_N])

    @property
    def radius_m(self) -> float:
        """The current shrinking-ball radius r(n)."""
        return float(K.ball_radius(self._prm, self.n_nodes))

    @property
    def robot_node(self) -> int:
        """The tree node the robot enters (−1: none reachable)."""
        return int(self._g.meta[K.M_BOT])

    @property
    def dropped_edges(self) -> int:
        """Edges not stored because a neighbour list was full (samples skipped included)."""
        return int(self._g.meta[K.M_DROPS_TOTAL])

    def nodes(self) -> F64:
        """(n, 2) world (x, y) of the nodes, the goal first."""
        n = self.n_nodes
        return np.stack([self._g.x[:n], self._g.y[:n]], axis=1)

    def cost_to_goal(self) -> F64:
        """(n,) g of every node (inf: not connected)."""
        return self._g.g[: self.n_nodes].copy()

    def parents(self) -> npt.NDArray[np.int32]:
        """(n,) parent of every node (−1: the goal, or not in the tree)."""
        return self._g.parent[: self.n_nodes].copy()

    # ------------------------------------------------------------ growth

    def _reserve(self, more: int) -> None:
        g = self._g
        n = int(g.meta[K.M_N])
        cap, k = g.x.shape[0], g.nbr.shape[1]
        full = g.meta[K.M_DROPS] > 0 or g.meta[K.M_MAXDEG] > 0.75 * k
        need_k = min(2 * k, _MAX_NEIGHBOURS) if full else k
        g.meta[K.M_DROPS] = 0
        if n + more + 1 > cap or need_k > k:
            new_cap = max(cap, 2 * (n + more + 1))
            self._g = _resized(g, new_cap, need_k)
            self._costs = np.zeros(new_cap)
            self._mark = np.zeros(new_cap, np.uint8)

    def _c_best(self) -> float:
        if self.config.informed_fraction == 0.0 or self._robot is None:
            return math.inf
        return self._robot_cost

    def _grow(self, count: int, rnd: F64 | None = None) -> None:
        assert self._robot is not None
        self._reserve(count)
        if rnd is None:
            rnd = self._rng.random((count, 4))
        K.grow(
            self._g,
            self.field.unit,
            self._prm,
            rnd,
            self._robot[0],
            self._robot[1],
            self._c_best(),
            self._costs,
        )
        self.samples += count
        self._reconnect_robot()

    def _as_uniforms(self, xy: F64) -> F64:
        """`grow`'s (B, 4) draws that make the kernel take the points `xy` as they are (the
        uniform branch: no robot bias, no informed draw)."""
        prm = self._prm
        rnd = np.ones((len(xy), 4))
        rnd[:, 1] = (xy[:, 0] - prm[K.P_OX]) / prm[K.P_XW]
        rnd[:, 2] = (xy[:, 1] - prm[K.P_OY]) / prm[K.P_YH]
        return rnd

    def _tube(self, count: int) -> F64:
        """`count` draws: SEED_FRACTION of them in the tube around the seed paths (a uniform
        arc position over all of them, a normal offset across of σ SEED_TUBE_M), the rest as
        usual."""
        rnd = self._rng.random((count, 4))
        if not self._seeds:
            return rnd
        a = np.concatenate([p[:-1] for p in self._seeds])
        seg = np.concatenate([np.diff(p, axis=0) for p in self._seeds])
        length = np.hypot(seg[:, 0], seg[:, 1])
        arc = np.concatenate([[0.0], np.cumsum(length)])
        if arc[-1] <= 0:
            return rnd
        pick = self._rng.random(count) < SEED_FRACTION
        m = int(pick.sum())
        s = self._rng.random(m) * arc[-1]
        k = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)
        ln = np.maximum(length[k], 1e-12)
        base = a[k] + seg[k] * ((s - arc[k]) / ln)[:, None]
        normal = np.stack([-seg[k, 1], seg[k, 0]], axis=1) / ln[:, None]
        xy = base + normal * (SEED_TUBE_M * self._rng.standard_normal(m))[:, None]
        rnd[pick] = self._as_uniforms(xy)
        return rnd

    def _warm_start(self, budget: int | None) -> int:
        """Insert the coarse seed paths' points (goal first); returns the samples spent."""
        assert self._robot is not None
        self._seeds = []
        for v in SEED_VALID:
            p = coarse_seed_path(self.field, self._robot, self.goal_xy, valid=v)
            if len(p) >= 2 and not any(
                q.shape == p.shape and np.array_equal(q, p) for q in self._seeds
            ):
                self._seeds.append(p)
        done = 0
        for p in self._seeds:
            pts = _resample(p, SEED_SPACING_M)[::-1]
            if budget is not None:
                pts = pts[: max(0, budget - done)]
            for lo in range(0, len(pts), _BATCH):
                part = pts[lo : lo + _BATCH]
                self._grow(len(part), self._as_uniforms(part))
                done += len(part)
        return done

    def plan(
        self,
        start_xy: tuple[float, float],
        max_samples: int | None = None,
        time_budget_s: float | None = None,
        warm_start: bool = False,
    ) -> float:
        """Grow the graph from the robot at `start_xy`; returns the path cost (inf: none yet).

        Stops after `max_samples` samples or `time_budget_s` seconds, whichever comes first
        (5000 samples when neither is given); samples are drawn in batches of 256 (a time budget
        is checked between batches). Can be called again to keep growing.

        `warm_start`: first solve a coarse grid (`coarse_seed_path`, blocks of SEED_FACTOR
        cells), insert a node every SEED_SPACING_M along its path (each counts as a sample),
        then draw SEED_FRACTION of the remaining samples of this call in a tube around it (σ
        SEED_TUBE_M across), the rest as usual. Deterministic like the rest (a count, a seed).
        """
        if max_samples is not None and max_samples < 0:
            raise ConfigError(f"max_samples must be ≥ 0, got {max_samples}")
        if time_budget_s is not None and not time_budget_s >= 0:
            raise ConfigError(f"time_budget_s must be ≥ 0, got {time_budget_s}")
        self.set_robot(start_xy)
        if max_samples is None and time_budget_s is None:
            max_samples = _DEFAULT_SAMPLES
        t0 = time.perf_counter()
        done = self._warm_start(max_samples) if warm_start else 0
        while max_samples is None or done < max_samples:
            if time_budget_s is not None and time.perf_counter() - t0 >= time_budget_s:
                break
            count = _BATCH if max_samples is None else min(_BATCH, max_samples - done)
            self._grow(count, self._tube(count) if warm_start else None)
            done += count
        return self.path_cost()

    # ------------------------------------------------------------ the robot

    def _reconnect_robot(self) -> None:
        """updatePathRobot: enter the tree at the best node near the robot, make it consistent."""
        if self._robot is None:
            return
        g, prm = self._g, self._prm
        x, y = self._robot
        rad = self.config.robot_radius_m
        r = K.ball_radius(prm, self.n_nodes)
        for _ in range(3):
            b, _c = K.robot_entry(g, self.field.unit, prm, x, y, rad)
            if b == g.meta[K.M_BOT]:
                break
            g.meta[K.M_BOT] = b
            if b >= 0:
                K.reduce_inconsistency(g, r, prm[K.P_EPS])
        b, c = K.robot_entry(g, self.field.unit, prm, x, y, rad)
        g.meta[K.M_BOT] = b
        self._robot_cost = float(c)

    def set_robot(self, xy: tuple[float, float]) -> None:
        """Move the robot to `xy` (InputError if off the map or on an invalid cell).

        The robot enters the tree at the node within `robot_radius_m` with the least segment
        cost + cost-to-goal; that node is made consistent (reduceInconsistency) first."""
        self._robot = self.field.check_point("robot position", xy)
        self._reconnect_robot()

    def path(self) -> F64:
        """(N, 2) world polyline from the robot to the goal along the parents; (0, 2) if none."""
        b = self.robot_node
        if self._robot is None or b < 0 or not math.isfinite(self._robot_cost):
            return np.zeros((0, 2))
        g = self._g
        pts = [self._robot]
        v = b
        for _ in range(self.n_nodes + 1):
            pts.append((float(g.x[v]), float(g.y[v])))
            if v == 0:
                return np.asarray(pts, dtype=np.float64)
            v = int(g.parent[v])
            if v < 0:
                break
        return np.zeros((0, 2))

    def path_cost(self) -> float:
        """`path_cost` of `path()` on the current field (inf if there is none)."""
        p = self.path()
        return path_cost(self.field, p) if len(p) else math.inf

    # ------------------------------------------------------------ changes

    def update_costmap(self, costmap: Costmap) -> dict[str, int]:
        """Take a new costmap on the same grid: re-cost the edges that touch changed cells,
        orphan the subtrees behind raised tree edges (propogateDescendants), update the ends of
        lowered edges, and reduce the inconsistency until the robot's node is consistent.

        Returns counts: changed_cells, edges (re-costed), raised, lowered, orphans, pops."""
        if not isinstance(costmap, Costmap) or costmap.spec != self.field.spec:
            got = costmap.spec if isinstance(costmap, Costmap) else type(costmap).__name__
            raise InputError(f"costmap must be a Costmap on {self.field.spec}, got {got}")
        new = CostField.from_costmap(costmap, self.config)
        old_u, new_u = self.field.unit, new.unit
        changed = old_u != new_u
        stats = {"changed_cells": int(changed.sum())}
        self.field = new
        if not stats["changed_cells"]:
            stats.update(edges=0, raised=0, lowered=0, orphans=0, pops=0)
            return stats
        marked = self._marked_buckets(changed)
        out = K.update_edges(self._g, new_u, self._prm, marked, self._mark)
        stats.update(zip(("edges", "raised", "lowered", "orphans", "pops"), out, strict=True))
        self._reconnect_robot()
        return stats

    def _marked_buckets(self, changed: npt.NDArray[np.bool_]) -> npt.NDArray[np.uint8]:
        br, bc = self._g.bucket_head.shape
        res, bs = self._prm[K.P_RES], self._prm[K.P_BS]
        rows, cols = np.nonzero(changed)
        m = np.zeros((br, bc), np.uint8)
        for lo in (0.0, 1.0):  # both edges of each cell (a cell may straddle two buckets)
            r = np.minimum(((rows + lo) * res / bs).astype(np.int64), br - 1)
            c = np.minimum(((cols + lo) * res / bs).astype(np.int64), bc - 1)
            m[r, c] = 1
        out = m.copy()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                sh = np.zeros_like(m)
                sh[max(dr, 0) : br + min(dr, 0), max(dc, 0) : bc + min(dc, 0)] = m[
                    max(-dr, 0) : br + min(-dr, 0), max(-dc, 0) : bc + min(-dc, 0)
                ]
                out |= sh
        return out

    # ------------------------------------------------------------ checks

    def settle(self) -> int:
        """Empty the queue (every node ε-consistent, not only the robot's); returns the pops."""
        g = self._g
        b = int(g.meta[K.M_BOT])
        g.meta[K.M_BOT] = -1
        pops = int(
            K.reduce_inconsistency(g, K.ball_radius(self._prm, self.n_nodes), self._prm[K.P_EPS])
        )
        g.meta[K.M_BOT] = b
        return pops

    def consistency_error(self) -> float:
        """max |lmc(v) − D(v)| over the nodes, D the cost-to-goal recomputed from scratch by
        Dijkstra over the graph's usable edges (v → u where v may take u as parent).

        inf if a node is connected in one and not the other. Meaningful after `settle()`
        (with the queue not empty, only the robot's node is guaranteed consistent)."""
        g = self._g
        n = self.n_nodes
        cnt = g.ncount[:n]
        rows = np.repeat(np.arange(n), cnt)
        mask = np.arange(g.nbr.shape[1])[None, :] < cnt[:, None]
        cols = g.nbr[:n][mask]
        w = g.ncost[:n][mask]
        usable = (g.nflag[:n][mask] & K.F_OUT) > 0
        ok = usable & np.isfinite(w)
        # distance to the goal along v -> u: Dijkstra from the goal over u -> v
        mat = csr_matrix((w[ok] + 1e-300, (cols[ok], rows[ok])), shape=(n, n))
        dist = dijkstra(mat, directed=True, indices=0)
        lmc = g.lmc[:n]
        fin_a, fin_b = np.isfinite(lmc), np.isfinite(dist)
        if (fin_a != fin_b).any():
            return math.inf
        return float(np.abs(lmc[fin_a] - dist[fin_a]).max(initial=0.0))
