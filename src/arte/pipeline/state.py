"""The file formats of the ARTE state and of the Off model: envelopes around plain dicts.

A state file is `{"format": FORMAT, "format_version": ..., **Arte.state_dict()}`: tensors and
plain values only, read with `core.io.read_torch_file` (archive checksums verified,
`weights_only`), written atomically. What the fields mean and how they are validated is
`Arte`'s business (`Arte.state_dict` / `Arte.load_state_dict`); this module only wraps them.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import torch

from arte.core.errors import CheckpointError
from arte.core.io import atomic_write_bytes, read_torch_file

FORMAT = "arte.pipeline.state"
OFFLINE_FORMAT = "arte.pipeline.offline"
FORMAT_VERSION = 1


def _write(path: str | os.PathLike[str], fmt: str, payload: dict[str, Any]) -> Path:
    buf = io.BytesIO()
    torch.save({"format": fmt, "format_version": FORMAT_VERSION, **payload}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def _read(path: str | os.PathLike[str], fmt: str, what: str) -> dict[str, Any]:
    p = Path(path)
    obj = read_torch_file(p, what)
    if not isinstance(obj, dict) or obj.get("format") != fmt:
        raise CheckpointError(f"{p}: not an {what} (no format {fmt!r})")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{p}: {what} format version {obj.get('format_version')!r}, this ARTE reads "
            f"{FORMAT_VERSION}"
        )
    return {k: v for k, v in obj.items() if k not in ("format", "format_version")}


def write_state(path: str | os.PathLike[str], state: dict[str, Any]) -> Path:
    """Write an `Arte.state_dict()` to `path` atomically."""
    return _write(path, FORMAT, state)


def read_state(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The `Arte.state_dict()` in a state file (envelope checked, contents not yet)."""
    return _read(path, FORMAT, "ARTE pipeline state")


def write_offline(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """Write an Off model's fields (bins, model, losses, samples) to `path` atomically."""
    return _write(path, OFFLINE_FORMAT, payload)


def read_offline(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The fields of an Off model file (envelope checked, contents not yet)."""
    return _read(path, OFFLINE_FORMAT, "Off model")
