"""One-file checkpoints of a learner: written atomically, read with `weights_only=True`.

The file holds `{"format": "arte.learning.checkpoint", "format_version": 1, "state": ...}`
where `state` is the learner's `state_dict()`: model, optimizer, memory, counters and RNG
states. After `load_checkpoint` the next steps are bit-identical to an uninterrupted run (on
the same device and thread count).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import torch

from arte.core.errors import CheckpointError
from arte.core.io import atomic_write_bytes, read_torch_file
from arte.learning.learners import Learner

FORMAT = "arte.learning.checkpoint"
FORMAT_VERSION = 1


def save_checkpoint(learner: Learner, path: str | os.PathLike[str]) -> Path:
    """Write `learner`'s full state to `path` atomically; returns the path."""
    buf = io.BytesIO()
    torch.save(
        {"format": FORMAT, "format_version": FORMAT_VERSION, "state": learner.state_dict()}, buf
    )
    return atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | os.PathLike[str]) -> dict:
    """Read and check the envelope of a checkpoint file; returns the learner state.

    Raises CheckpointError naming the file if it is missing, truncated, corrupt (a member's
    checksum), not a torch file, holds a pickled object that `weights_only` refuses, is not
    ours, or is from another version.
    """
    p = Path(path)
    obj = read_torch_file(p, "ARTE checkpoint")
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{p}: not an ARTE learner checkpoint (no format {FORMAT!r})")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{p}: checkpoint format version {obj.get('format_version')!r}, this ARTE reads "
            f"{FORMAT_VERSION}"
        )
    state = obj.get("state")
    if not isinstance(state, dict):
        raise CheckpointError(f"{p}: checkpoint has no learner state")
    return state


def load_checkpoint(learner: Learner, path: str | os.PathLike[str]) -> None:
    """Restore `learner` from `path`. On any error raises CheckpointError and leaves the learner
    exactly as it was."""
    state = read_checkpoint(path)
    try:
        learner.load_state_dict(state)
    except CheckpointError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
