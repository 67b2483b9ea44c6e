"""The ARTE state: its file format, the encoding of its parts as tensors, and its validation.

A state file is `{"format": FORMAT, "format_version": ..., **Arte.state_dict()}`
(`core.io.write_envelope`): tensors and plain values only, read with `core.io.read_torch_file`
(archive checksums verified, `weights_only`), written atomically. `check_state` validates a
state against an `Arte`'s config, learner and model before anything is applied, so a state
that does not fit changes nothing.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from arte.core.errors import CheckpointError, InputError
from arte.core.io import ENVELOPE_VERSION, read_envelope, write_envelope
from arte.learning.learners import OnlineLearner
from arte.learning.wheelnet import WheelPatchNet
from arte.mapping.gridmap import GridMap
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import check_bins, check_model_state
from arte.supervision.cost import CostBins
from arte.supervision.generator import Sample, View

FORMAT = "arte.pipeline.state"
"""The `format` field of an ARTE state file."""
FORMAT_VERSION = ENVELOPE_VERSION

_META_FIELDS = 7
"""Columns of the pending samples' meta tensor: cost, stamp_s, x, y, yaw_rad, speed_mps,
known_fraction (the `Sample` fields after the patch, in order)."""


def write_state(path: str | os.PathLike[str], state: dict[str, Any]) -> Path:
    """Write an `Arte.state_dict()` to `path` atomically."""
    return write_envelope(path, FORMAT, state)


def read_state(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The `Arte.state_dict()` in a state file (envelope checked, contents not yet)."""
    return read_envelope(path, FORMAT, "ARTE pipeline state")


def pending_to_tensors(pending: Sequence[Sample]) -> dict[str, torch.Tensor]:
    """Samples not yet learned from as {"patch": (P, 3, N, N), "meta": (P, 7) float64,
    "view_patch": (V, 3, N, N), "view_meta": (V, 3) float64: owner index, known_fraction,
    range_m} (their far views, `Sample.views`)."""
    views = [(i, v) for i, s in enumerate(pending) for v in s.views]
    return {
        "patch": torch.from_numpy(np.stack([s.patch for s in pending]))
        if pending
        else torch.zeros(0),
        "meta": torch.tensor(
            [
                [s.cost, s.stamp_s, s.x, s.y, s.yaw_rad, s.speed_mps, s.known_fraction]
                for s in pending
            ],
            dtype=torch.float64,
        ).reshape(-1, _META_FIELDS),
        "view_patch": torch.from_numpy(np.stack([v.patch for _, v in views]))
        if views
        else torch.zeros(0),
        "view_meta": torch.tensor(
            [[i, v.known_fraction, v.range_m] for i, v in views], dtype=torch.float64
        ).reshape(-1, 3),
    }


def map_to_tensors(gmap: GridMap) -> dict[str, Any]:
    """A map's `state_dict()` with its arrays as tensors and its tuples as lists (what a
    `weights_only` torch file holds)."""
    return {
        k: torch.from_numpy(v)
        if isinstance(v, np.ndarray)
        else (list(v) if isinstance(v, tuple) else v)
        for k, v in gmap.state_dict().items()
    }


class CheckedState(NamedTuple):
    """A state that `check_state` found to fit, decoded, ready to apply.

    Attributes:
        bins: the C_r bins (None for Mean).
        pending: the samples not yet learned from.
        samples_seen, scans, step_count: the loop's counters.
        map: the map, rebuilt, or None when the state holds none.
    """

    bins: CostBins | None
    pending: list[Sample]
    samples_seen: int
    scans: int
    step_count: int
    map: GridMap | None
    replay_left: int = 0


def _pending_from(pend: Mapping[str, Any], n: int) -> list[Sample]:
    meta, patches = pend["meta"], pend["patch"]
    if isinstance(meta, torch.Tensor) and meta.numel() == 0:
        meta = meta.reshape(0, _META_FIELDS)
    if not isinstance(meta, torch.Tensor) or meta.ndim != 2 or meta.shape[1] != _META_FIELDS:
        raise CheckpointError(f"pending samples: meta is not a (P, {_META_FIELDS}) tensor")
    if meta.shape[0] and (
        not isinstance(patches, torch.Tensor)
        or tuple(patches.shape) != (meta.shape[0], 3, n, n)
        or not bool(torch.isfinite(patches).all())
        or not bool(torch.isfinite(meta[:, 0]).all())
    ):
        raise CheckpointError(f"pending samples: patches are not finite (P, 3, {n}, {n})")
    views: list[list[View]] = [[] for _ in range(meta.shape[0])]
    vmeta, vpatch = pend.get("view_meta"), pend.get("view_patch")  # absent: an older state
    if isinstance(vmeta, torch.Tensor) and vmeta.numel():
        if (
            vmeta.ndim != 2
            or vmeta.shape[1] != 3
            or not isinstance(vpatch, torch.Tensor)
            or tuple(vpatch.shape) != (vmeta.shape[0], 3, n, n)
            or not bool(torch.isfinite(vpatch).all())
            or not bool(torch.isfinite(vmeta).all())
        ):
            raise CheckpointError(f"pending samples: views are not finite (V, 3, {n}, {n})")
        for k, (owner, known, range_m) in enumerate(vmeta.tolist()):
            if not (float(owner).is_integer() and 0 <= owner < meta.shape[0]):
                raise CheckpointError(f"pending samples: view {k} belongs to no sample")
            views[int(owner)].append(
                View(vpatch[k].numpy().astype(np.float32), float(known), float(range_m))
            )
    out = []
    for i in range(meta.shape[0]):
        cost, stamp, x, y, yaw, speed, known = (float(v) for v in meta[i].tolist())
        patch = patches[i].numpy().astype(np.float32)
        out.append(Sample(patch, cost, stamp, x, y, yaw, speed, known, tuple(views[i])))
    return out


def _replay_from(obj: object) -> int:
    """The rehearsal steps left (`ArteConfig.replay_steps`) in a state's "replay" entry; 0
    for a state from before the replay."""
    if obj is None:
        return 0
    left = obj.get("left") if isinstance(obj, Mapping) else None
    if not isinstance(left, int) or isinstance(left, bool) or not 0 <= left <= 10**4:
        raise CheckpointError(f"replay: steps left must be an int in [0, 10**4], got {left!r}")
    return left


def check_state(
    state: object,
    config: ArteConfig,
    learner: OnlineLearner | None,
    model: WheelPatchNet | None,
) -> CheckedState:
    """Validate an `Arte.state_dict()` for an ARTE with `config`, `learner` and `model`
    (keys, shapes, dtypes, finite values, bins against the classes, memory labels in range,
    the method) and decode it; CheckpointError on any mismatch. Nothing is changed: the caller
    applies the result."""
    if not isinstance(state, Mapping):
        raise CheckpointError(f"state must be a mapping, got {type(state).__name__}")
    if state.get("method") != config.method or state.get("num_classes") != config.num_classes:
        raise CheckpointError(
            f"state is for method {state.get('method')!r} with {state.get('num_classes')} "
            f"classes; this ARTE runs {config.method!r} with {config.num_classes}"
        )
    try:
        bins = None
        if state.get("bins") is not None:
            bins = CostBins(tuple(float(e) for e in state["bins"]))
            check_bins(bins, config)
        pending = _pending_from(state["pending"], config.patch_cells)
        replay_left = _replay_from(state.get("replay"))
        counters = state["counters"]
        samples_seen, scans = int(counters["samples_seen"]), int(counters["scans"])
        step_count = int(counters.get("step_count", 0))
        if min(samples_seen, scans, step_count) < 0:
            raise CheckpointError(f"negative counters {dict(counters)}")
        probe: GridMap | None = None
        if state.get("map") is not None:
            probe = GridMap(config.map)
            probe.load_state_dict(
                {
                    k: v.numpy() if isinstance(v, torch.Tensor) else v
                    for k, v in state["map"].items()
                }
            )
        if learner is not None:
            if not isinstance(state.get("learner"), Mapping):
                raise CheckpointError("state has no learner")
            learner.check_state(state["learner"])
        elif model is not None:
            check_model_state(state.get("model"), config)
    except CheckpointError:
        raise
    except InputError as exc:
        raise CheckpointError(str(exc)) from exc
    except Exception as exc:
        raise CheckpointError(f"malformed ARTE state ({type(exc).__name__}: {exc})") from exc
    return CheckedState(bins, pending, samples_seen, scans, step_count, probe, replay_left)


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "CheckedState",
    "check_state",
    "map_to_tensors",
    "pending_to_tensors",
    "read_state",
    "write_state",
]
