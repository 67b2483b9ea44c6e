"""Dense inference of C_r over the map (paper Sec. IV-D): the costmap the planner reads.

**The costmap's footprint is the training footprint.** A costmap cell is a place for the robot's
centre; its cost is Π_θ on exactly the mosaic a sample there would have: the four N/2 x N/2
wheel patches cut around the wheel contact points (`supervision.patches.cut_wheel_patch`, with
the robot geometry's wheel offsets), for the robot at that place with heading h, h running over
`CostmapConfig.headings_rad` (map frame; the probabilities are averaged over the headings).

Geometry: costmap cell (i, j) covers map cells (s i .. s i + s - 1, s j .. s j + s - 1) for the
stride s = `stride_m` / resolution cells; the robot's centre is placed at the centre of map cell
(s i + s // 2, s j + s // 2) (the costmap cell's centre for odd s). The costmap's GridSpec shares
the map's origin. A wheel at offset (dx, dy) (rotated by h) sits in map cell
(r + floor(0.5 + dy / res), c + floor(0.5 + dx / res)): what `GridSpec.world_to_index` gives at
that pose, so the costmap and the sample generator cut the same cells.

Fast path (`WheelPatchNet`): the wheel embedding is computed for every needed phase of the
stride in one pass over the zero-padded map (`WheelPatchNet.embed_windows`: each cell's
features once; unobserved cells, all zero, cost almost nothing), the four embeddings of a
cell are gathered at the wheel offsets, and the 2 x 2 combination runs as one 1 x 1
convolution over their concatenation: for one heading about as much work as one dense pass of
the network. This dense pass is `model_costmap(..., sparse=False)`: the reference of the
sparse pass below (tests, `arte bench cycle`).
Any other model gets the plain path: every mosaic cut and classified in batches (the reference
of the tests and of `arte bench cycle`).

Sparse pass (issue 32, the default): the work only where the map was observed.
`WheelPatchNet.footprint_logits` embeds in one numba pass only the wheel windows that hold a
non-blank cell (C_n x known not all zero), each non-blank cell's features computed once and
folded into its windows (a window's blank cells counted, not computed), and only the features
that can be non-zero on the map's input ranges (the others are zero everywhere: a third of
them on the cycle bench's model, so a third of the products go); splits the 2 x 2
combination's first layer by wheel (z = b + sum_q W_q e_q), so each window's products with
the weights of the wheels that read it are one matrix product per phase (a blank window's one
row), summed per costmap cell by a gather; and runs the head, as matrix products, on the
cells with a non-blank window only, the others taking the blank footprint's logits. The
observed fraction comes from integer window counts (`_kernels.wheel_values`, mapped to the
pooling's own float values), the lethal mask from the constraint cells themselves
(`_kernels.body_hits`), the readout from one kernel over the distinct cells
(`_kernels.readout_columns`). A map with a NaN or an infinity takes the dense pass. Equal to
the dense pass within float rounding (cost and uncertainty: the sums in another order;
|difference| <= 1e-5, held by `tests/costmap/test_sparse_pass.py`) and to the bit (observed,
unknown, lethal); 2.7-2.8 x faster in the loop on the cycle bench's map (BENCHMARKS.md,
"Issue 32: the sparse pass, final"). A fast model without `footprint_logits` runs the dense
pass, its combination and head only on the cells with an observed footprint where at most
`SPARSE_MAX_ACTIVE` of them have one.
The loop keeps its costmap with `costmap.incremental.IncrementalCostmap` (only the cells whose
footprint reads a changed input are redone; everything after a learning step, an off-lattice
scroll or a settings change): the same costmap within float rounding; on the cycle bench's drive
nearly every pass is whole (BENCHMARKS.md, "Issue 32, item 5").

Cost = the median class / (K - 1) under the (heading-averaged) softmax (`CostmapConfig.readout`;
"expected": E[class] / (K - 1)); uncertainty = its entropy over
log K; unknown where the wheel patches' observed fraction is below `min_known_fraction`
(outside the map counts as unobserved, as in the sample generator), and that fraction is the
costmap's `observed` layer; lethal where a constraint cell lies under the robot's body
rectangle at any of the headings.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.limits import check_number
from arte.core.robot import RobotGeometry
from arte.core.types import F32, GridSpec, cells_of
from arte.supervision.cost import READOUTS, normalised_entropy, readout_level


class FootprintModel(Protocol):
    """What the fast costmap path needs of Π_θ (`WheelPatchNet` has it).

    `embed(x, stride)`: (B, C_in, H, W) -> (B, C, H', W'), the wheel embedding of the N/2 x N/2
    window with top-left (i * stride, j * stride). `combine(e)`: (B, 4 C, h, w), the four wheel
    embeddings concatenated in the mosaic's quadrant order (FL, FR, RL, RR) -> (B, K, h, w)
    logits. A model may also have `embed_windows(x, stride, grids)` (`embed` of several window
    grids of one map in one pass: `WheelPatchNet.embed_windows`), or else `prepare(x)`
    (per-cell features, shape-preserving) and `embed_prepared(p, stride)` (`embed` from
    them): the costmap then embeds the map once for all the wheel phases. A model with
    `footprint_logits(x, pad, stride, grids, wheels, shape)` (`WheelPatchNet.footprint_logits`)
    gets the sparse pass (module docstring); it may return None to decline it.
    """

    patch_size: int

    def embed(self, x: torch.Tensor, stride: int) -> torch.Tensor: ...

    def combine(self, e: torch.Tensor) -> torch.Tensor: ...


@dataclass(frozen=True, slots=True)
class CostmapConfig:
    """How the costmap is made.

    Attributes:
        stride_m: side of a costmap cell (0.25 m = one wheel patch); a whole number of map
            cells (`stride_cells(resolution)`: 5 at 0.05 m).
        patch_m: side of the model's patch (0.5 m: two wheel patches); an even number N of
            map cells (`patch_cells(resolution)`: 10 at 0.05 m), N/2 per wheel patch. The one
            setting of the patch: `ArteConfig` sets `supervision.patch_m` from it.
        min_known_fraction: cells whose wheel patches are less observed are unknown.
        headings_rad: robot headings (map frame) the footprint is evaluated at; the cost is the
            mean over them. Default one heading, the map's x axis: measured in docs/arte.md
            (the terrain's feel is nearly isotropic, and each heading costs one more pass).
        robot: the robot whose footprint is scored; in the loop a copy of `ArteConfig.robot`,
            set from it.
        readout: how a cell's cost is read from the class probabilities: "median" (the
            default: the median class, each class spread over its interval; the Bayes estimate
            of an ordinal class under absolute error) or "expected" (E[k], the first design).
            Held out, the two rank places alike (Spearman within 0.02) and have the same MAE,
            but the expected class is pulled toward the middle of the scale by a flat
            softmax's tails, and the median keeps more of the road's lead on the ground
            beside it: the planner's road-to-strip ratio rose in 8 of 8 cases, 1.16-2.02 to
            1.18-2.72 (docs/arte.md, "The readout").
    """

    stride_m: float = 0.25
    patch_m: float = 0.5
    min_known_fraction: float = 0.5
    headings_rad: tuple[float, ...] = (0.0,)
    robot: RobotGeometry = field(default_factory=RobotGeometry)
    readout: str = "median"

    def __post_init__(self) -> None:
        if self.readout not in READOUTS:
            raise ConfigError(
                f"CostmapConfig.readout must be one of {READOUTS}, got {self.readout!r}"
            )
        for name in ("stride_m", "patch_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"CostmapConfig.{name} must be a finite length > 0, got {v!r}")
        if not 0.0 <= self.min_known_fraction <= 1.0:
            raise ConfigError(
                f"min_known_fraction must be in [0, 1], got {self.min_known_fraction}"
            )
        if not self.headings_rad or not all(math.isfinite(h) for h in self.headings_rad):
            raise ConfigError(f"headings_rad must be finite angles, got {self.headings_rad!r}")
        # Limits (docs/settings.md): lengths at most 100 m; at most 64 headings (one dense
        # pass each); the pass's memory is checked by ArteConfig, which knows the map.
        for name in ("stride_m", "patch_m"):
            check_number("CostmapConfig", name, getattr(self, name), lo=0, lo_open=True, hi=100.0)
        check_number("CostmapConfig", "min_known_fraction", self.min_known_fraction, lo=0, hi=1)
        if len(self.headings_rad) > 64:
            raise ConfigError(
                f"CostmapConfig.headings_rad: {len(self.headings_rad)} headings, at most 64 "
                f"(each costs one dense pass)"
            )

    def stride_cells(self, resolution_m: float) -> int:
        """Map cells per costmap cell at this map resolution (ConfigError if not whole)."""
        return cells_of(self.stride_m, resolution_m, "CostmapConfig.stride_m")

    def patch_cells(self, resolution_m: float) -> int:
        """N, the model's patch side in cells at this resolution (ConfigError if not even)."""
        return cells_of(self.patch_m, resolution_m, "CostmapConfig.patch_m", even=True)


def costmap_spec(spec: GridSpec, config: CostmapConfig) -> GridSpec:
    """Geometry of the costmap of a map with geometry `spec` (same origin, s times coarser)."""
    s = config.stride_cells(spec.resolution_m)
    h, w = spec.shape
    if h < s or w < s:
        raise InputError(f"map {spec.shape} is smaller than one costmap cell ({s} cells)")
    return GridSpec(spec.resolution_m * s, (h // s, w // s), spec.origin_xy)


def wheel_offsets_cells(
    robot: RobotGeometry, heading_rad: float, resolution_m: float
) -> npt.NDArray[np.int64]:
    """(4, 2) (row, col) offsets from the robot's centre cell to its wheels' cells at a heading
    (order FL, FR, RL, RR), for a centre at a cell centre: floor(0.5 + d / res)."""
    off = robot.wheel_offsets()
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    dx = c * off[:, 0] - s * off[:, 1]
    dy = s * off[:, 0] + c * off[:, 1]
    return np.stack(
        [np.floor(0.5 + dy / resolution_m), np.floor(0.5 + dx / resolution_m)], axis=1
    ).astype(np.int64)


def body_kernel(
    robot: RobotGeometry, headings_rad: tuple[float, ...], resolution_m: float
) -> npt.NDArray[np.bool_]:
    """(2R+1, 2R+1) bool: cells whose centre lies under the robot's body rectangle at any of
    the headings, for the robot's centre at the kernel's centre cell."""
    half = 0.5 * math.hypot(robot.length_m, robot.width_m)
    r = math.ceil(half / resolution_m)
    d = np.arange(-r, r + 1) * resolution_m
    yy, xx = np.meshgrid(d, d, indexing="ij")
    out = np.zeros(xx.shape, bool)
    for h in headings_rad:
        c, s = math.cos(h), math.sin(h)
        along = c * xx + s * yy
        across = -s * xx + c * yy
        out |= (np.abs(along) <= robot.length_m / 2) & (np.abs(across) <= robot.width_m / 2)
    return out


def _check(cn: np.ndarray, known: np.ndarray, lethal: np.ndarray, spec: GridSpec) -> None:
    h, w = spec.shape
    if not isinstance(cn, np.ndarray) or cn.shape != (3, h, w) or cn.dtype != np.float32:
        got = f"{cn.shape} {cn.dtype}" if isinstance(cn, np.ndarray) else type(cn).__name__
        raise InputError(f"cn must be a (3, {h}, {w}) float32 array, got {got}")
    for name, m in (("known", known), ("lethal", lethal)):
        if not isinstance(m, np.ndarray) or m.shape != (h, w) or m.dtype != np.bool_:
            got = f"{m.shape} {m.dtype}" if isinstance(m, np.ndarray) else type(m).__name__
            raise InputError(f"{name} must be a ({h}, {w}) bool array, got {got}")


class _Layout:
    """Index arithmetic shared by every path: padding and, per heading and wheel, where the
    wheel patch of costmap cell (0, 0) starts in the padded map. Depends on the map's shape
    and resolution, not on its origin: kept per (shape, resolution, config)."""

    def __new__(cls, spec: GridSpec, config: CostmapConfig) -> _Layout:
        key = (spec.shape, spec.resolution_m, config)
        cached = _LAYOUTS.get(key)
        if cached is None:
            cached = super().__new__(cls)
            cached._build(spec, config)
            if len(_LAYOUTS) > 32:
                _LAYOUTS.clear()
            _LAYOUTS[key] = cached
        # a shallow copy whose costmap geometry follows this map's origin (the cached one is
        # never changed: safe to share between threads)
        layout = copy.copy(cached)
        layout.cspec = costmap_spec(spec, config)
        return layout

    def __copy__(self) -> _Layout:
        other = object.__new__(_Layout)
        other.__dict__.update(self.__dict__)
        return other

    def _build(self, spec: GridSpec, config: CostmapConfig) -> None:
        self.config = config
        self.cspec = costmap_spec(spec, config)
        self.stride = s = config.stride_cells(spec.resolution_m)
        self.patch_cells = config.patch_cells(spec.resolution_m)
        self.half = self.patch_cells // 2
        self.lo = self.half // 2  # cells of a wheel patch before its centre cell
        res = spec.resolution_m
        self.offsets = [wheel_offsets_cells(config.robot, h, res) for h in config.headings_rad]
        self.kernel = body_kernel(config.robot, config.headings_rad, res)
        reach = max(int(np.abs(o).max()) for o in self.offsets) + self.half
        self.pad = max(reach, self.kernel.shape[0] // 2) + s
        # top-left (row, col) in the padded map of wheel q's patch for costmap cell (0, 0)
        self.starts = [self.pad + s // 2 + o - self.lo for o in self.offsets]
        # the wheel phases: which embedding rows / cols each phase (the windows' top-left
        # modulo the stride) must cover, every wheel using it taking a window
        hc, wc = self.cspec.shape
        need: dict[tuple[int, int], list[int]] = {}
        for starts in self.starts:
            for r0, c0 in starts:
                key = (int(r0) % s, int(c0) % s)
                kr, kc = int(r0) // s, int(c0) // s
                lo_r, lo_c, hi_r, hi_c = need.get(key, [kr, kc, kr, kc])
                need[key] = [min(lo_r, kr), min(lo_c, kc), max(hi_r, kr), max(hi_c, kc)]
        self.need = need
        # per phase, the grid of wheel windows: top-left (row, col) in the padded map and size
        self.grids = {
            (pr, pc): (pr + s * lo_r, pc + s * lo_c, hi_r - lo_r + hc, hi_c - lo_c + wc)
            for (pr, pc), (lo_r, lo_c, hi_r, hi_c) in need.items()
        }
        # per heading, each wheel's (grid, row, col) of the window of costmap cell (0, 0)
        order = list(self.grids)
        self.wheels = [
            [
                (
                    order.index((int(r0) % s, int(c0) % s)),
                    int(r0) // s - need[(int(r0) % s, int(c0) % s)][0],
                    int(c0) // s - need[(int(r0) % s, int(c0) % s)][1],
                )
                for r0, c0 in starts
            ]
            for starts in self.starts
        ]
        # the same as arrays: (P, 4) grids, (headings, 4, 3) wheels
        self.grid_array = np.array(list(self.grids.values()), np.int64).reshape(-1, 4)
        self.wheel_array = np.array(self.wheels, np.int64).reshape(-1, 4, 3)

    def pad_map(self, x: torch.Tensor) -> torch.Tensor:
        p = self.pad
        return F.pad(x, (p, p, p, p))


def _wheel_sums(layout: _Layout, grid: torch.Tensor) -> list[list[torch.Tensor]]:
    """Per heading and wheel, (Hc, Wc) sums of `grid` (1, 1, H, W) over each cell's wheel
    patch (zero padding outside the map): one strided pooling per wheel, only where needed."""
    s, (hc, wc), half = layout.stride, layout.cspec.shape, layout.half
    gp = layout.pad_map(grid)
    out = []
    for starts in layout.starts:
        sums = []
        for r0, c0 in starts:
            win = gp[:, :, r0 : r0 + s * (hc - 1) + half, c0 : c0 + s * (wc - 1) + half]
            sums.append(F.avg_pool2d(win, half, stride=s)[0, 0] * (half * half))
        out.append(sums)
    return out


_LAYOUTS: dict[tuple[object, ...], _Layout] = {}

SPARSE_MAX_ACTIVE = 0.5
"""`model_costmap`'s sparse pass runs where at most this share of the costmap's cells has an
observed footprint; above it the dense pass (the gather costs what the skipped cells save: on
the cycle bench's map, 61 % active, the two took the same time, 1.00-1.04x; BENCHMARKS.md)."""


LETHAL_SPARSE_MAX = 0.02
"""`_lethal_cells` visits the marked cells where at most this share of the map is marked, and
pools the mask over the map above it."""


def _pooled_known(layout: _Layout, known: npt.NDArray[np.bool_]) -> torch.Tensor:
    """(Hc, Wc) mean over the headings of the wheel patches' observed fraction."""
    sums = _wheel_sums(layout, torch.from_numpy(known.astype(np.float32))[None, None])
    n = layout.half * layout.half * 4 * len(sums)
    return torch.stack([s for per in sums for s in per]).sum(0) / n


_COUNT_VALUES: dict[int, npt.NDArray[np.float32]] = {}


def _count_values(half: int) -> npt.NDArray[np.float32]:
    """(half² + 1,) float32: what `_wheel_sums` gives for a wheel window holding n observed
    cells, n = 0 .. half² (torch's average pooling times half², which is not always n: 15 /
    25 * 25 reads 15.000001), computed by the same torch call; cached per window side."""
    got = _COUNT_VALUES.get(half)
    if got is None:
        n = half * half
        win = torch.zeros((n + 1, half, half))
        for c in range(n + 1):
            win[c].view(-1)[:c] = 1.0
        # the windows side by side, one row of (1, 1, half, half (n + 1)) as in _wheel_sums
        row = win.permute(1, 0, 2).reshape(1, 1, half, half * (n + 1))
        got = (F.avg_pool2d(row, half, stride=half)[0, 0, 0] * n).numpy().astype(np.float32)
        _COUNT_VALUES[half] = got
    return got


def _observed(layout: _Layout, known: npt.NDArray[np.bool_]) -> torch.Tensor:
    """`_pooled_known` from integer counts of each wheel phase's windows (one numba pass over
    the map for all the wheels; the same float32 values, to the bit: each wheel's count
    mapped to `_wheel_sums`'s value and the same torch sum over the wheels)."""
    from arte.costmap._kernels import wheel_values

    hc, wc = layout.cspec.shape
    per_wheel = np.empty((layout.wheel_array.shape[0] * 4, hc, wc), np.float32)
    wheel_values(
        known, layout.pad, layout.half, layout.stride, layout.grid_array,
        layout.wheel_array.reshape(-1, 3), _count_values(layout.half), per_wheel,
    )  # fmt: skip
    n = layout.half * layout.half * per_wheel.shape[0]
    return torch.from_numpy(per_wheel).sum(0) / n


def _pooled_lethal(layout: _Layout, lethal: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    s, (hc, wc) = layout.stride, layout.cspec.shape
    if not lethal.any():
        return np.zeros((hc, wc), bool)
    r = layout.kernel.shape[0] // 2
    lp = layout.pad_map(torch.from_numpy(lethal.astype(np.float32))[None, None])
    top = layout.pad + s // 2 - r
    rows = np.flatnonzero(layout.kernel.any(axis=1))
    cols = np.flatnonzero(layout.kernel.any(axis=0))
    box = layout.kernel[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    if box.all():  # an axis-aligned rectangle: a separable max pooling
        win = lp[:, :, top + rows[0] :, top + cols[0] :]
        kh, kw = box.shape
        hit = F.max_pool2d(F.max_pool2d(win, (kh, 1), stride=(s, 1)), (1, kw), stride=(1, s))
        hit = hit[0, 0, :hc, :wc]
    else:
        k = torch.from_numpy(layout.kernel.astype(np.float32))[None, None]
        hit = F.conv2d(lp[:, :, top:, top:], k, stride=s)[0, 0, :hc, :wc]
    return (hit > 0).numpy()


def mean_costmap(
    cn: F32,
    known: npt.NDArray[np.bool_],
    lethal: npt.NDArray[np.bool_],
    spec: GridSpec,
    config: CostmapConfig | None = None,
) -> Costmap:
    """The paper's rule-based Mean: the equal-weight average of the three C_n channels over the
    observed cells of the footprint's wheel patches (mean over the headings); uncertainty 0
    where observed."""
    cfg = config or CostmapConfig()
    _check(cn, known, lethal, spec)
    lay = _Layout(spec, cfg)
    hc, wc = lay.cspec.shape
    csums = _wheel_sums(lay, torch.from_numpy(cn.mean(axis=0) * known)[None, None])
    ksums = _wheel_sums(lay, torch.from_numpy(known.astype(np.float32))[None, None])
    cost = torch.zeros((hc, wc))
    for cs, ks in zip(csums, ksums, strict=True):
        num, den = sum(cs), sum(ks)
        assert isinstance(num, torch.Tensor) and isinstance(den, torch.Tensor)
        cost += torch.where(den > 0, num / den.clamp_min(1e-9), torch.zeros(()))
    cost_np = (cost / len(lay.starts)).clamp_(0, 1).numpy().astype(np.float32)
    observed = _pooled_known(lay, known).clamp_(0, 1).numpy().astype(np.float32)
    unknown = observed < cfg.min_known_fraction
    return Costmap(
        lay.cspec, cost_np, unknown.astype(np.float32), _pooled_lethal(lay, lethal), unknown,
        observed,
    )  # fmt: skip


def _blank_logits(model: FootprintModel, half: int) -> torch.Tensor:
    """(K,) logits of a footprint whose four wheel windows are all zero (unobserved: the
    costmap reads C_n x known), from the model's own embedding of a zero window (the same
    arithmetic as the map pass's blank windows)."""
    zero = torch.zeros((1, model_in_channels(model), half, half))
    embed_windows = getattr(model, "embed_windows", None)
    if callable(embed_windows):
        e = embed_windows(zero, half, [(0, 0, 1, 1)])[0]
    else:
        e = model.embed(zero, half)
    return model.combine(torch.cat([e] * 4, dim=1))[0, :, 0, 0]


def model_in_channels(model: object) -> int:
    """C_in of a footprint model (3, C_n's channels, unless it says otherwise)."""
    return int(getattr(model, "in_channels", 3))


def _footprint_logits(
    model: FootprintModel, x: torch.Tensor, lay: _Layout, active: torch.Tensor | None = None
) -> list[torch.Tensor]:
    """Per heading, (K, Hc, Wc) logits of the mosaics (fast path).

    `active`: flat (row-major) indices of the costmap cells to classify; every other cell's
    footprint must be blank (all four wheel windows zero at every heading) and takes the
    blank footprint's logits (`_blank_logits`). The 2 x 2 combination then runs on the active
    cells only (`combine` is per cell, so a 1 x n row of them gives the same values)."""
    s, (hc, wc) = lay.stride, lay.cspec.shape
    xp = lay.pad_map(x)
    half = lay.half
    need, grids = lay.need, lay.grids
    # a model's own pass over all the phases (`embed_windows`) where it has one; else
    # per-cell features once for every phase (`prepare`); else `embed` from C_n
    embed_windows = getattr(model, "embed_windows", None)
    if callable(embed_windows):
        embedded = embed_windows(xp, s, list(grids.values()))
    else:
        prepare = getattr(model, "prepare", None)
        embed_prepared = getattr(model, "embed_prepared", None)
        embed = model.embed
        if callable(prepare) and callable(embed_prepared):
            xp = prepare(xp)
            embed = embed_prepared
        embedded = [
            embed(xp[:, :, r : r + s * (rows - 1) + half, c : c + s * (cols - 1) + half], s)
            for r, c, rows, cols in grids.values()
        ]
    phases = {key: (e, need[key][0], need[key][1]) for key, e in zip(grids, embedded, strict=True)}
    blank = _blank_logits(model, half) if active is not None else None
    if active is not None:  # each phase's embeddings as (C, rows * cols), row-major
        flat = {key: e[0].reshape(e.shape[1], -1) for key, (e, _, _) in phases.items()}
        ai, aj = active // wc, active % wc
    out = []
    for starts in lay.starts:
        parts = []
        for r0, c0 in starts:
            key = (int(r0) % s, int(c0) % s)
            e, lo_r, lo_c = phases[key]
            kr, kc = int(r0) // s - lo_r, int(c0) // s - lo_c
            if active is None:
                parts.append(e[:, :, kr : kr + hc, kc : kc + wc])
            else:  # (1, C, 1, n): the active cells' embeddings in a row
                idx = (ai + kr) * e.shape[3] + (aj + kc)
                parts.append(flat[key].index_select(1, idx)[None, :, None])
        if active is None:
            logits = model.combine(torch.cat(parts, dim=1))[0]
        else:
            assert blank is not None
            logits = blank[:, None].repeat(1, hc * wc)
            if len(active):
                logits.index_copy_(1, active, model.combine(torch.cat(parts, dim=1))[0, :, 0])
            logits = logits.view(-1, hc, wc)
        out.append(logits)
    return out


_NO_LOGITS = np.zeros((0, 0), np.float32)


def _readout_by_cell(
    by_cell: list[tuple[torch.Tensor, torch.Tensor]], cells: int, readout: str
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Flat (cells,) cost and entropy from `footprint_logits`'s per-heading (indices, (K, n +
    1) logits, the last column the blank footprint's): the heading-averaged softmax, read out
    (`_kernels.readout_columns`; at one heading on the distinct columns only)."""
    from arte.costmap._kernels import readout_columns

    if readout not in READOUTS:
        raise InputError(f"readout must be one of {READOUTS}, got {readout!r}")
    cost, ent = np.empty(cells, np.float32), np.empty(cells, np.float32)
    if len(by_cell) == 1:
        idx, lg = by_cell[0]
        p = torch.softmax(lg.float(), dim=0).numpy()
        readout_columns(p, lg.float().numpy(), idx.numpy(), readout == "median", cost, ent)
        return cost, ent
    probs = []
    for idx, lg in by_cell:
        ph = torch.softmax(lg.float(), dim=0)
        full = ph[:, -1:].repeat(1, cells)
        full.index_copy_(1, idx, ph[:, :-1])
        probs.append(full)
    p = torch.stack(probs).mean(0).numpy()
    readout_columns(p, _NO_LOGITS, np.arange(cells), readout == "median", cost, ent)
    return cost, ent


def _lethal_cells(layout: _Layout, lethal: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """`_pooled_lethal` (the same mask) from the marked cells themselves: each visits the
    costmap cells whose body reaches it (`_kernels.body_hits`). Where many cells are marked
    the pooling is cheaper."""
    from arte.costmap._kernels import body_hits

    marked = np.count_nonzero(lethal)
    if marked > LETHAL_SPARSE_MAX * lethal.size:
        return _pooled_lethal(layout, lethal)
    out = np.zeros(layout.cspec.shape, bool)
    if marked:
        s = layout.stride
        body_hits(lethal, layout.kernel, s, s // 2, out)
    return out


def cut_mosaics(cn_known: torch.Tensor, lay: _Layout, starts: np.ndarray) -> torch.Tensor:
    """(Hc * Wc, 3, N, N): every cell's mosaic for one heading (row-major), from the padded
    (1, 3, Hp, Wp) map; the plain path and its tests."""
    s, (hc, wc), half = lay.stride, lay.cspec.shape, lay.half
    quads = []
    for r0, c0 in starts:
        win = F.unfold(cn_known[:, :, r0:, c0:], half, stride=s)  # (1, 3 half^2, L)
        rows = (cn_known.shape[2] - r0 - half) // s + 1
        cols = (cn_known.shape[3] - c0 - half) // s + 1
        win = win.view(3, half, half, rows, cols)[:, :, :, :hc, :wc]
        quads.append(win.permute(3, 4, 0, 1, 2).reshape(hc * wc, 3, half, half))
    top = torch.cat([quads[0], quads[1]], dim=3)
    bottom = torch.cat([quads[2], quads[3]], dim=3)
    return torch.cat([top, bottom], dim=2)


def _plain_logits(
    model: torch.nn.Module, x: torch.Tensor, lay: _Layout, batch: int = 4096
) -> list[torch.Tensor]:
    hc, wc = lay.cspec.shape
    xp = lay.pad_map(x)
    out = []
    for starts in lay.starts:
        mosaics = cut_mosaics(xp, lay, starts)
        logits = torch.cat([model(mosaics[i : i + batch]) for i in range(0, len(mosaics), batch)])
        out.append(logits.T.reshape(-1, hc, wc))
    return out


@torch.no_grad()
def model_costmap(
    model: FootprintModel | torch.nn.Module,
    cn: F32,
    known: npt.NDArray[np.bool_],
    lethal: npt.NDArray[np.bool_],
    spec: GridSpec,
    config: CostmapConfig | None = None,
    plain: bool = False,
    sparse: bool = True,
) -> Costmap:
    """The learned costmap: Π_θ on every cell's footprint mosaic (see the module docstring).

    `plain=True` forces the plain path (cut every mosaic, classify in batches) even for a
    model with the fast path: the reference the fast path is checked and timed against.
    `sparse` (fast path, the default): a model with `footprint_logits` (`WheelPatchNet`'s
    "pooled") computes only the wheel windows and the cells whose footprint holds an observed
    cell (the module docstring, "Sparse pass"); any other fast model runs the combination
    and the head only on those cells where at most `SPARSE_MAX_ACTIVE` of the cells have
    one. `sparse=False` is the dense pass over every cell of before issue 32
    (`embed_windows`, `combine` on the whole grid, the observed fraction and the lethal mask
    pooled over the map): the reference `arte bench cycle` times the sparse pass against,
    equal to it within float rounding (cost, uncertainty) and to the bit (observed, unknown,
    lethal).
    """
    cfg = config or CostmapConfig()
    _check(cn, known, lethal, spec)
    lay = _Layout(spec, cfg)
    if getattr(model, "patch_size", lay.patch_cells) != lay.patch_cells:
        raise InputError(
            f"model patch_size {getattr(model, 'patch_size', None)} != the config's "
            f"{lay.patch_cells} cells ({cfg.patch_m:g} m at {spec.resolution_m:g} m)"
        )
    hc, wc = lay.cspec.shape
    fast = callable(getattr(model, "embed", None)) and callable(getattr(model, "combine", None))
    tables = getattr(model, "footprint_logits", None)
    by_cell = None
    if fast and not plain and sparse and callable(tables):
        # reads the weights only (no module called: the training mode does not matter)
        by_cell = tables(
            torch.from_numpy(cn)[None], lay.pad, lay.stride, lay.grid_array, lay.wheel_array,
            (hc, wc), known,
        )  # fmt: skip
    if by_cell is not None:
        observed_t = _observed(lay, known)
    else:
        observed_t = _pooled_known(lay, known)
        x = torch.from_numpy(cn * known)[None]
        was_training = bool(getattr(model, "training", False))
        if isinstance(model, torch.nn.Module):
            model.eval()
        try:
            if fast and not plain:
                seen = np.flatnonzero(observed_t.numpy() > 0)
                dense = not sparse or len(seen) > SPARSE_MAX_ACTIVE * observed_t.numel()
                active = None if dense else torch.from_numpy(seen)
                per_heading = _footprint_logits(model, x, lay, active)  # type: ignore[arg-type]
            elif isinstance(model, torch.nn.Module):
                per_heading = _plain_logits(model, x, lay)
            else:
                raise InputError(
                    "the model must be a torch Module or have embed/combine, got "
                    f"{type(model).__name__}"
                )
        finally:
            if isinstance(model, torch.nn.Module) and was_training:
                model.train()
    if by_cell is not None:
        flat_cost, flat_ent = _readout_by_cell(by_cell, hc * wc, cfg.readout)
        cost, ent = flat_cost.reshape(hc, wc), flat_ent.reshape(hc, wc)
        lethal_c = _lethal_cells(lay, lethal)
    else:
        p = torch.stack([torch.softmax(lg.float(), dim=0) for lg in per_heading]).mean(0).numpy()
        cost = readout_level(p, cfg.readout, axis=0)
        ent = normalised_entropy(p, axis=0)
        lethal_c = _pooled_lethal(lay, lethal)
    observed = observed_t.clamp_(0, 1).numpy().astype(np.float32)
    unknown = observed < cfg.min_known_fraction
    ent = np.where(unknown, np.float32(1.0), ent).astype(np.float32)
    return Costmap(lay.cspec, cost.astype(np.float32), ent, lethal_c, unknown, observed)
