"""The loop's costmap, recomputed only where its inputs changed (issue 32).

`IncrementalCostmap.update` returns what `model_costmap` would return on the same inputs
(within float rounding: the same per-cell arithmetic, the 2 x 2 combination's matrix products
blocked differently), recomputing only the costmap cells whose footprint reads a map cell whose
input changed since the last call:

- the inputs are C_n x known, known and the lethal mask (all that `model_costmap` reads);
- a map cell changed if any of them differs from the last call's at the same world place, or
  if the map's scroll brought it in; the costmap cells near an edge the map scrolled away from
  are dirty too (their footprint read cells the scroll dropped);
- a costmap cell reads the map cells within the layout's reach (wheel offsets + half a patch,
  the body kernel); a changed cell dirties every costmap cell within `ceil(pad / s) + 1`
  costmap cells (`_Layout.pad` bounds the reach), a conservative dilation;
- the dirty cells are recomputed in boxes (one per band of `BAND` costmap rows, over the band's
  dirty columns), each by `model_costmap` on a crop of the map with a margin of at least
  `_Layout.pad` cells, aligned to the costmap's lattice, so the crop's cells read exactly the
  map cells the whole map's do (the map's zero padding where the crop meets its edge).

Everything is recomputed (`model_costmap` over the whole map) on the first call, when the
model's parameters changed (a learning step, a loaded state: torch's in-place version counters
of the parameters and buffers, so no caller must say so), when the settings, the model, the map's
shape or resolution changed, when the map scrolled by a whole number of cells that is not a
multiple of the stride (the costmap's lattice follows the map's origin, so after such a scroll no
costmap cell covers the ground it covered before), or when the dirty boxes would cover more than
`MAX_PARTIAL` of the costmap.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import numpy.typing as npt
import torch

from arte.core.costmap import Costmap
from arte.core.types import F32, GridSpec
from arte.costmap.build import CostmapConfig, FootprintModel, _check, _Layout, model_costmap

BAND = 16
"""Costmap rows per box of a partial recompute."""
GAP = 8
"""Costmap columns between two dirty runs of a band below which they share a box."""
MAX_PARTIAL = 0.6
"""A partial recompute whose boxes would cover more of the costmap than this recomputes all."""


def weights_version(model: object) -> tuple[tuple[int, int], ...]:
    """Identity and in-place version of each parameter and buffer of a torch module (any
    optimiser step or `load_state_dict` bumps a version); () for anything else."""
    if not isinstance(model, torch.nn.Module):
        return ()
    tensors = [*model.parameters(), *model.buffers()]
    return tuple((id(t), int(getattr(t, "_version", 0))) for t in tensors)


class IncrementalCostmap:
    """`model_costmap` of the loop's map, kept between calls (see the module docstring).

    Attributes:
        full_passes: calls that recomputed the whole costmap.
        partial_passes: calls that recomputed some boxes (or none: nothing changed).
        cells_recomputed: costmap cells recomputed by the partial passes (their boxes).
    """

    def __init__(self, config: CostmapConfig) -> None:
        self.config = config
        self.full_passes = 0
        self.partial_passes = 0
        self.cells_recomputed = 0
        self.last_kind = ""
        """"full" or "partial": what the last `update` did."""
        self.full_reasons: Counter[str] = Counter()
        """Why the full passes were full: "first", "weights" (the model's parameters
        changed), "settings" (the model, the map's shape or resolution, the config), "scroll"
        (off the costmap's lattice, or beyond the map), "changed" (the dirty boxes would cover
        more than MAX_PARTIAL)."""
        self._key: tuple[object, ...] | None = None
        self._cn: F32 | None = None
        self._known: npt.NDArray[np.bool_] | None = None
        self._lethal: npt.NDArray[np.bool_] | None = None
        self._origin: tuple[int, int] = (0, 0)
        self._costmap: Costmap | None = None

    def reset(self) -> None:
        """Forget the cache: the next `update` recomputes everything."""
        self._key = None
        self._cn = self._known = self._lethal = None
        self._costmap = None

    def update(
        self,
        model: FootprintModel | torch.nn.Module,
        cn: F32,
        known: npt.NDArray[np.bool_],
        lethal: npt.NDArray[np.bool_],
        spec: GridSpec,
    ) -> Costmap:
        """The costmap of these inputs (`model_costmap(model, cn, known, lethal, spec,
        config)`), recomputed only where they changed since the last call. The inputs are kept
        by reference for the next call's comparison: do not change them in place afterwards
        (pass copies)."""
        cfg = self.config
        _check(cn, known, lethal, spec)
        res = spec.resolution_m
        origin = (round(spec.origin_xy[1] / res), round(spec.origin_xy[0] / res))  # (row, col)
        key = (id(model), weights_version(model), spec.shape, res, cfg)
        old = self._costmap
        partial = None
        if old is None or self._key is None:
            reason = "first"
        elif key[0] == self._key[0] and key[1] != self._key[1]:
            reason = "weights"
        elif key != self._key:
            reason = "settings"
        else:
            partial, reason = self._partial(model, cn, known, lethal, spec, origin)
        if partial is None:
            out = model_costmap(model, cn, known, lethal, spec, cfg)
            self.full_passes += 1
            self.full_reasons[reason] += 1
            self.last_kind = "full"
        else:
            out = partial
            self.partial_passes += 1
            self.last_kind = "partial"
        self._key = key
        # references, not copies: the loop's inputs are new arrays every pass
        self._cn, self._known, self._lethal = cn, known, lethal
        self._origin = origin
        self._costmap = out
        return out

    def _partial(
        self,
        model: FootprintModel | torch.nn.Module,
        cn: F32,
        known: npt.NDArray[np.bool_],
        lethal: npt.NDArray[np.bool_],
        spec: GridSpec,
        origin: tuple[int, int],
    ) -> tuple[Costmap | None, str]:
        """The costmap by shifting the last one and recomputing the dirty boxes; None and why
        where a whole recompute is due (a scroll off the lattice, too much changed)."""
        assert self._cn is not None and self._known is not None and self._lethal is not None
        old = self._costmap
        assert old is not None
        lay = _Layout(spec, self.config)
        s, res = lay.stride, spec.resolution_m
        h, w = spec.shape
        hc, wc = lay.cspec.shape
        dr, dc = origin[0] - self._origin[0], origin[1] - self._origin[1]
        if dr % s or dc % s or abs(dr) >= h or abs(dc) >= w:
            return None, "scroll"
        # map cells whose inputs changed at the same world place, or came in with the scroll
        changed = np.ones((h, w), bool)
        nr0, nr1 = max(0, -dr), min(h, h - dr)  # rows of the new map the old one also covers
        nc0, nc1 = max(0, -dc), min(w, w - dc)
        o = (slice(nr0 + dr, nr1 + dr), slice(nc0 + dc, nc1 + dc))
        n = (slice(nr0, nr1), slice(nc0, nc1))
        x_new = cn[:, n[0], n[1]] * known[n]
        x_old = self._cn[:, o[0], o[1]] * self._known[o]
        changed[n] = (
            (x_new != x_old).any(axis=0)
            | (known[n] != self._known[o])
            | (lethal[n] != self._lethal[o])
        )
        # costmap cells whose footprint reads a changed cell (conservative dilation)
        d = math.ceil(lay.pad / s) + 1
        hb, wb = -(-h // s), -(-w // s)
        grid = np.zeros((hb * s, wb * s), bool)
        grid[:h, :w] = changed
        blocks = np.asarray(grid.reshape(hb, s, wb, s).any(axis=(1, 3)), bool)
        dirty = _dilate(blocks, d)[:hc, :wc]
        # cells of the new costmap the old one did not cover
        ir, jc = dr // s, dc // s
        covered = np.zeros((hc, wc), bool)
        covered[max(0, -ir) : min(hc, hc - ir), max(0, -jc) : min(wc, wc - jc)] = True
        dirty |= ~covered
        # cells whose footprint reached map cells the scroll dropped, where those held data
        # (beyond the new edge: the zero padding now, data before)
        if dr > 0 and self._dropped_data(slice(0, dr), slice(None)):
            dirty[: d + 1] = True
        elif dr < 0 and self._dropped_data(slice(h + dr, h), slice(None)):
            dirty[max(0, hc - d - 1) :] = True
        if dc > 0 and self._dropped_data(slice(None), slice(0, dc)):
            dirty[:, : d + 1] = True
        elif dc < 0 and self._dropped_data(slice(None), slice(w + dc, w)):
            dirty[:, max(0, wc - d - 1) :] = True
        boxes = _boxes(dirty)
        cells = sum((i1 - i0) * (j1 - j0) for i0, i1, j0, j1 in boxes)
        if cells > MAX_PARTIAL * hc * wc:
            return None, "changed"
        # the old costmap moved to the new origin
        cost = np.zeros((hc, wc), np.float32)
        unc = np.ones((hc, wc), np.float32)
        leth = np.zeros((hc, wc), bool)
        unk = np.ones((hc, wc), bool)
        obs = np.zeros((hc, wc), np.float32)
        ci = (slice(max(0, -ir), min(hc, hc - ir)), slice(max(0, -jc), min(wc, wc - jc)))
        co = (slice(ci[0].start + ir, ci[0].stop + ir), slice(ci[1].start + jc, ci[1].stop + jc))
        assert old.observed is not None
        for dst, src in (
            (cost, old.cost),
            (unc, old.uncertainty),
            (leth, old.lethal),
            (unk, old.unknown),
            (obs, old.observed),
        ):
            dst[ci] = src[co]
        m = s * math.ceil(lay.pad / s)  # crop margin: a multiple of the stride, >= the reach
        for i0, i1, j0, j1 in boxes:
            r0, c0 = max(0, s * i0 - m), max(0, s * j0 - m)
            r1, c1 = min(h, s * i1 + m), min(w, s * j1 + m)
            sub = GridSpec(
                res,
                (r1 - r0, c1 - c0),
                (spec.origin_xy[0] + c0 * res, spec.origin_xy[1] + r0 * res),
            )
            part = model_costmap(
                model,
                np.ascontiguousarray(cn[:, r0:r1, c0:c1]),
                np.ascontiguousarray(known[r0:r1, c0:c1]),
                np.ascontiguousarray(lethal[r0:r1, c0:c1]),
                sub,
                self.config,
            )
            a, b = i0 - r0 // s, j0 - c0 // s
            src_box = (slice(a, a + i1 - i0), slice(b, b + j1 - j0))
            assert part.observed is not None
            for dst, src in (
                (cost, part.cost),
                (unc, part.uncertainty),
                (leth, part.lethal),
                (unk, part.unknown),
                (obs, part.observed),
            ):
                dst[i0:i1, j0:j1] = src[src_box]
        self.cells_recomputed += cells
        return Costmap(lay.cspec, cost, unc, leth, unk, obs), ""

    def _dropped_data(self, rows: slice, cols: slice) -> bool:
        """Whether the last call's map held any input in these (storage: its own) cells."""
        assert self._cn is not None and self._known is not None and self._lethal is not None
        return bool(
            (self._cn[:, rows, cols] * self._known[rows, cols]).any()
            or self._known[rows, cols].any()
            or self._lethal[rows, cols].any()
        )  # fmt: skip


def _dilate(mask: npt.NDArray[np.bool_], d: int) -> npt.NDArray[np.bool_]:
    """`mask` dilated by a (2d+1)² square (separable running maxima)."""
    out = mask.copy()
    for axis in (0, 1):
        src = out.copy()
        n = src.shape[axis]
        for k in range(1, d + 1):
            if k >= n:
                break
            lo = [slice(None)] * 2
            hi = [slice(None)] * 2
            lo[axis], hi[axis] = slice(0, n - k), slice(k, n)
            out[tuple(lo)] |= src[tuple(hi)]
            out[tuple(hi)] |= src[tuple(lo)]
    return out


def _boxes(dirty: npt.NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """(i0, i1, j0, j1) boxes covering the dirty cells: per band of BAND rows, each run of its
    dirty columns (runs less than GAP apart merged: a box's crop costs a margin), over the
    band's rows between its first and last dirty ones."""
    out = []
    hc = dirty.shape[0]
    for b0 in range(0, hc, BAND):
        band = dirty[b0 : b0 + BAND]
        rows = np.flatnonzero(band.any(axis=1))
        if not len(rows):
            continue
        cols = np.flatnonzero(band.any(axis=0))
        cuts = np.flatnonzero(np.diff(cols) > GAP)
        starts = [int(cols[0]), *(int(cols[k + 1]) for k in cuts)]
        ends = [*(int(cols[k]) + 1 for k in cuts), int(cols[-1]) + 1]
        for j0, j1 in zip(starts, ends, strict=True):
            out.append((b0 + int(rows[0]), b0 + int(rows[-1]) + 1, j0, j1))
    return out


__all__ = ["BAND", "MAX_PARTIAL", "IncrementalCostmap", "weights_version"]
