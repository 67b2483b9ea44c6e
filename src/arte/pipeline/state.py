"""Save and resume the whole ARTE state in one file.

The file holds, as tensors and plain values only (read with `torch.load(weights_only=True)`):
the method, the C_r bins, the learner state (model, optimizer, memory, counters, RNG states;
for `off`, the model weights), the loop's counters and pending samples, and, optionally, the
map's moments. It is written atomically. A file that does not fit raises CheckpointError and
leaves the running state untouched.
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from arte.core.errors import CheckpointError, InputError
from arte.core.io import atomic_write_bytes
from arte.mapping.gridmap import GridMap
from arte.supervision.cost import CostBins
from arte.supervision.generator import Sample

if TYPE_CHECKING:
    from arte.pipeline.arte import Arte, OfflineModel

FORMAT = "arte.pipeline.state"
FORMAT_VERSION = 1


def _map_state(arte: Arte) -> dict[str, Any] | None:
    if arte.map is None:
        return None
    st = arte.map.state_dict()
    return {
        k: torch.from_numpy(v)
        if isinstance(v, np.ndarray)
        else (list(v) if isinstance(v, tuple) else v)
        for k, v in st.items()
    }


def save_state(arte: Arte, path: str | os.PathLike[str], include_map: bool = False) -> Path:
    """Write the ARTE state to `path` atomically (the map too if `include_map`)."""
    pending = arte._queue
    state: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "method": arte.config.method,
        "num_classes": arte.config.num_classes,
        "bins": list(arte.bins.edges) if arte.bins else None,
        "learner": arte.learner.state_dict() if arte.learner else None,
        "model": (
            {k: v.detach().clone() for k, v in arte.model.state_dict().items()}
            if arte.model is not None
            else None
        ),
        "counters": {"samples_seen": arte.samples_seen, "scans": arte.scans},
        "pending": {
            "patch": torch.from_numpy(np.stack([s.patch for s in pending]))
            if pending
            else torch.zeros(0),
            "meta": torch.tensor(
                [
                    [s.cost, s.stamp_s, s.x, s.y, s.yaw_rad, s.speed_mps, s.known_fraction]
                    for s in pending
                ],
                dtype=torch.float64,
            ),
        },
        "map": _map_state(arte) if include_map else None,
    }
    buf = io.BytesIO()
    torch.save(state, buf)
    return atomic_write_bytes(path, buf.getvalue())


def read_state(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check the envelope of a state file."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such ARTE state file")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CheckpointError(f"{p}: not a readable ARTE state ({first})") from exc
    except Exception as exc:
        raise CheckpointError(f"{p}: not a readable ARTE state ({type(exc).__name__})") from exc
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{p}: not an ARTE pipeline state (no format {FORMAT!r})")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{p}: state format version {obj.get('format_version')!r}, this ARTE reads {FORMAT_VERSION}"
        )
    return obj


def load_state(arte: Arte, path: str | os.PathLike[str]) -> None:
    """Restore `arte` from `path`; on any error raise CheckpointError and change nothing."""
    obj = read_state(path)
    cfg = arte.config
    if obj.get("method") != cfg.method or obj.get("num_classes") != cfg.num_classes:
        raise CheckpointError(
            f"{path}: state is for method {obj.get('method')!r} with {obj.get('num_classes')} "
            f"classes; this ARTE runs {cfg.method!r} with {cfg.num_classes}"
        )
    try:
        bins = CostBins(tuple(obj["bins"])) if obj.get("bins") is not None else None
        pend = obj["pending"]
        meta = pend["meta"]
        patches = pend["patch"]
        pending = [
            Sample(patches[i].numpy().astype(np.float32), *(float(v) for v in meta[i].tolist()))
            for i in range(meta.shape[0])
        ]
        counters = obj["counters"]
        samples_seen, scans = int(counters["samples_seen"]), int(counters["scans"])
        map_state = obj.get("map")
        if map_state is not None:
            map_state = {
                k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in map_state.items()
            }
            probe = GridMap(arte.config.map)
            probe.load_state_dict(map_state)  # validates before the running state changes
    except CheckpointError:
        raise
    except InputError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    except Exception as exc:
        raise CheckpointError(
            f"{path}: malformed ARTE state ({type(exc).__name__}: {exc})"
        ) from exc
    # Learner or model: validated (and rolled back on failure) by their own loaders.
    if arte.learner is not None:
        if not isinstance(obj.get("learner"), dict):
            raise CheckpointError(f"{path}: state has no learner")
        try:
            arte.learner.load_state_dict(obj["learner"])
        except CheckpointError as exc:
            raise CheckpointError(f"{path}: {exc}") from exc
    elif arte.model is not None:
        try:
            arte.model.load_state_dict(obj["model"])
        except Exception as exc:
            raise CheckpointError(f"{path}: model does not fit ({exc})") from exc
    arte.bins = bins
    arte._queue = pending
    arte.samples_seen, arte.scans = samples_seen, scans
    if map_state is not None:
        arte.map = probe
    arte._dirty = True


OFFLINE_FORMAT = "arte.pipeline.offline"


def save_offline(model: OfflineModel, path: str | os.PathLike[str]) -> Path:
    """Write an Off model (bins, weights, training losses) to `path` atomically."""
    buf = io.BytesIO()
    torch.save(
        {
            "format": OFFLINE_FORMAT,
            "format_version": FORMAT_VERSION,
            "bins": list(model.bins.edges),
            "model": model.model_state,
            "losses": list(model.losses),
            "samples": model.samples,
        },
        buf,
    )
    return atomic_write_bytes(path, buf.getvalue())


def load_offline(path: str | os.PathLike[str]) -> OfflineModel:
    """Read `save_offline`'s file; CheckpointError naming the file if it is not one."""
    from arte.pipeline.arte import OfflineModel

    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such Off model file")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{p}: not a readable Off model ({type(exc).__name__})") from exc
    if not isinstance(obj, dict) or obj.get("format") != OFFLINE_FORMAT:
        raise CheckpointError(f"{p}: not an ARTE Off model (no format {OFFLINE_FORMAT!r})")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{p}: Off model format version {obj.get('format_version')!r}")
    try:
        return OfflineModel(
            CostBins(tuple(float(e) for e in obj["bins"])),
            dict(obj["model"]),
            tuple(float(v) for v in obj["losses"]),
            int(obj["samples"]),
        )
    except Exception as exc:
        raise CheckpointError(f"{p}: malformed Off model ({exc})") from exc
