"""The one envelope of ARTE's torch files."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from arte.core.errors import CheckpointError, InputError
from arte.core.io import read_envelope, write_envelope


def test_an_envelope_round_trips_its_payload_and_its_bytes_are_the_plain_dict(
    tmp_path: Path,
) -> None:
    payload = {"a": torch.arange(3), "b": [1.0, 2.0]}
    path = write_envelope(tmp_path / "x.pt", "arte.test", payload)
    got = read_envelope(path, "arte.test", "test file")
    assert set(got) == {"a", "b"} and torch.equal(got["a"], payload["a"])
    raw = torch.load(path, weights_only=True)
    assert list(raw)[:2] == ["format", "format_version"] and raw["format_version"] == 1


def test_other_formats_versions_and_payload_keys_are_refused(tmp_path: Path) -> None:
    path = write_envelope(tmp_path / "x.pt", "arte.test", {"a": 1})
    with pytest.raises(CheckpointError, match="not an other file"):
        read_envelope(path, "arte.other", "other file")
    later = write_envelope(tmp_path / "v2.pt", "arte.test", {"a": 1}, version=2)
    with pytest.raises(CheckpointError, match="format version 2"):
        read_envelope(later, "arte.test", "test file")
    with pytest.raises(InputError, match="format"):
        write_envelope(tmp_path / "y.pt", "arte.test", {"format": "x"})
    with pytest.raises(CheckpointError, match="no such"):
        read_envelope(tmp_path / "missing.pt", "arte.test", "test file")
