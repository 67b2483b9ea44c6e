"""The one costmap file format of the studies and tools: costmaps as named arrays of an `.npz`.

A file holds one or more costmaps, each under a prefix ("final" and "planner" in a Table II
run's `maps/<key>.npz`; none in a bag run's `costmaps/costmap_<stamp>.npz`), beside any other
arrays the writer adds (a trajectory, a stamp). A costmap `p` is five arrays:

- `p_cost`, `p_uncertainty`: float, `precision` of the writer (float16: a study's many maps,
  to a few 1e-4 on the [0, 1] scale; float32: a bag's snapshots, as the loop made them);
- `p_lethal`, `p_unknown`: bool;
- `p_grid`: float64 (resolution m, rows, cols, origin x, origin y), the `GridSpec`.

Without a prefix the names are bare (`cost`, ..., `grid`). `read_costmap` also reads the bag
snapshots written before this format (bare `cost`, `uncertainty`, `lethal`, `unknown` with
`origin_xy` and `resolution_m` in place of `grid`), so every old file stays readable.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.io import atomic_write
from arte.core.types import GridSpec

LAYERS = ("cost", "uncertainty", "lethal", "unknown", "grid")
"""The arrays of one costmap, in the order they are written."""


def _name(prefix: str, layer: str) -> str:
    return f"{prefix}_{layer}" if prefix else layer


def costmap_arrays(
    cm: Costmap, prefix: str = "", precision: npt.DTypeLike = np.float16
) -> dict[str, np.ndarray]:
    """`cm` as the named arrays of the module docstring, its float layers as `precision`."""
    return {
        _name(prefix, "cost"): cm.cost.astype(precision),
        _name(prefix, "uncertainty"): cm.uncertainty.astype(precision),
        _name(prefix, "lethal"): cm.lethal,
        _name(prefix, "unknown"): cm.unknown,
        _name(prefix, "grid"): np.array(
            [cm.spec.resolution_m, *cm.spec.shape, *cm.spec.origin_xy], np.float64
        ),
    }


def write_costmaps(
    path: str | os.PathLike[str],
    costmaps: Mapping[str, Costmap],
    precision: npt.DTypeLike = np.float16,
    **extra: npt.ArrayLike,
) -> Path:
    """Write `costmaps` (prefix -> costmap; "" for one without a prefix) and the `extra` arrays
    as one compressed `.npz` at `path`, atomically (a crash leaves the old file or the new)."""
    arrays: dict[str, npt.ArrayLike] = {}
    for prefix, cm in costmaps.items():
        arrays.update(costmap_arrays(cm, prefix, precision))
    clash = sorted(set(arrays) & set(extra))
    if clash:
        raise InputError(f"{path}: extra arrays {clash} would overwrite a costmap's")
    arrays.update(extra)
    return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]


def read_costmap(z: Mapping[str, np.ndarray], prefix: str = "") -> Costmap:
    """The costmap `prefix` of an opened `.npz` (or a dict) in this format, or without a
    prefix in the bag snapshots' earlier one (the module docstring); as float32. InputError
    naming the arrays there when it holds neither."""
    names = {layer: _name(prefix, layer) for layer in LAYERS}
    if names["grid"] in z:
        res, rows, cols, x0, y0 = (float(v) for v in z[names["grid"]])
        spec = GridSpec(res, (int(rows), int(cols)), (x0, y0))
    elif not prefix and "origin_xy" in z and "resolution_m" in z and "cost" in z:
        x0, y0 = (float(v) for v in np.asarray(z["origin_xy"]).reshape(2))
        spec = GridSpec(float(z["resolution_m"]), tuple(z["cost"].shape), (x0, y0))
    else:
        raise InputError(
            f"no costmap {prefix or '(no prefix)'!r} here; the arrays are "
            f"{', '.join(sorted(z)) or 'none'}"
        )
    return Costmap(
        spec,
        z[names["cost"]].astype(np.float32),
        z[names["uncertainty"]].astype(np.float32),
        z[names["lethal"]].astype(bool),
        z[names["unknown"]].astype(bool),
    )


def has_costmap(z: Mapping[str, np.ndarray], prefix: str) -> bool:
    """Whether `z` holds costmap `prefix` in this format."""
    return _name(prefix, "grid") in z and _name(prefix, "cost") in z


__all__ = ["LAYERS", "costmap_arrays", "has_costmap", "read_costmap", "write_costmaps"]
