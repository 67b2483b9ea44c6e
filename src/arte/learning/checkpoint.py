"""One-file checkpoints of a learner: written atomically, read with `weights_only=True`.

The file holds `{"format": "arte.learning.checkpoint", "format_version": 1, "state": ...}`
(`core.io.write_envelope`) where `state` is the learner's `state_dict()`: model, optimizer,
memory, counters and RNG states. After `load_checkpoint` the next steps are bit-identical to an
uninterrupted run (on the same device and thread count).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from arte.core.errors import CheckpointError
from arte.core.io import ENVELOPE_VERSION, read_envelope, write_envelope
from arte.learning.learners import Learner

FORMAT = "arte.learning.checkpoint"
FORMAT_VERSION = ENVELOPE_VERSION


def save_checkpoint(learner: Learner, path: str | os.PathLike[str]) -> Path:
    """Write `learner`'s full state to `path` atomically; returns the path."""
    return write_envelope(path, FORMAT, {"state": learner.state_dict()})


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check the envelope of a checkpoint file; returns the learner state.

    Raises CheckpointError naming the file if it is missing, truncated, corrupt (a member's
    checksum), not a torch file, holds a pickled object that `weights_only` refuses, is not
    ours, or is from another version.
    """
    state = read_envelope(path, FORMAT, "ARTE learner checkpoint").get("state")
    if not isinstance(state, dict):
        raise CheckpointError(f"{Path(path)}: checkpoint has no learner state")
    return state


def load_checkpoint(learner: Learner, path: str | os.PathLike[str]) -> None:
    """Restore `learner` from `path`. On any error raises CheckpointError and leaves the learner
    exactly as it was."""
    state = read_checkpoint(path)
    try:
        learner.load_state_dict(state)
    except CheckpointError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
