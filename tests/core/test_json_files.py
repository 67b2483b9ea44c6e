"""Strict JSON files (issue 31): `core.io.atomic_write_json` never writes NaN or Infinity
(what Python's `json` writes by default and no strict reader takes); a value that may be
missing is written as null when the writer says so, and is an error otherwise."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from arte.core.errors import InputError
from arte.core.io import atomic_write_json, json_text


def _strict(text: str) -> object:
    def refuse(name: str) -> float:
        raise AssertionError(f"{name} in the file")

    return json.loads(text, parse_constant=refuse)


def test_nan_and_infinity_are_refused_naming_where(tmp_path):
    path = tmp_path / "r.json"
    for bad, where in (
        ({"a": [1.0, math.nan]}, r"\$\.a\[1\]=nan"),
        ({"b": {"c": math.inf}}, r"\$\.b\.c=inf"),
        ([-math.inf], r"\$\[0\]=-inf"),
    ):
        with pytest.raises(InputError, match=where) as err:
            atomic_write_json(path, bad)
        assert str(path) in str(err.value)
        assert not path.exists() and list(tmp_path.iterdir()) == []


def test_a_missing_value_may_be_written_as_null(tmp_path):
    path = tmp_path / "r.json"
    atomic_write_json(path, {"a": [1.5, math.nan], "b": (math.inf, -math.inf)}, nan_as_null=True)
    assert _strict(path.read_text()) == {"a": [1.5, None], "b": [None, None]}


def test_the_text_is_what_json_writes_for_a_finite_value(tmp_path):
    doc = {"x": [1, 2.5, "s", None, True], "y": {"z": np.float64(0.25)}}
    path = atomic_write_json(tmp_path / "r.json", doc, indent=2, newline=True)
    assert path.read_text() == json.dumps(doc, indent=2) + "\n"
    assert json_text((1, 2), indent=None) == "[1, 2]"


def test_what_is_no_json_is_refused_before_the_file_is_touched(tmp_path):
    path = tmp_path / "r.json"
    path.write_text('{"old": 1}')
    loop: list = []
    loop.append(loop)
    deep: list = []
    for _ in range(900):
        deep = [deep]
    for bad, phrase in (
        ({"x": object()}, r"\$\.x: an? object is not a JSON value"),
        ({"n": np.float32(1.0)}, r"float32 is not a JSON value"),
        (loop, r"\$\[0\] is a cycle"),
        (deep, r"nested deeper than 64"),
        ({1: "a", "1": "b"}, r"keys 1 and '1' both write as \"1\""),
        ({"n": 10**400}, r"too large for a float"),
    ):
        with pytest.raises(InputError, match=phrase):
            atomic_write_json(path, bad)
        assert path.read_text() == '{"old": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_no_writer_in_src_writes_json_without_the_strict_helper():
    """Every JSON file ARTE writes goes through `atomic_write_json` or the records' codec (both
    strict); a bare `json.dumps` whose text reaches a file may write NaN. The writers of the
    files other engineers are editing (issue 31) are listed and should shrink to none."""
    out = subprocess.run(
        ["git", "grep", "-n", "json.dump", "--", "src/arte"],
        capture_output=True, text=True, check=False,
    ).stdout  # fmt: skip
    if not out:
        pytest.skip("not a git checkout")
    allowed = {
        "src/arte/core/io.py",  # the helper
        "src/arte/sweep/records.py",  # the records' codec
        "src/arte/cli/bench.py",  # stdout, not a file
        "src/arte/cli/sim.py",  # stdout (and not ours to edit now)
        "src/arte/runners/bag_run.py",  # strict already (allow_nan=False, its own nulls)
        # others are editing these now (issue 31): to switch to atomic_write_json
        "src/arte/experiments/constraint_map/spec.py",  # a digest of the identity, not a file
        "src/arte/sweep/store.py",
    }
    offenders = [ln for ln in out.splitlines() if ln.split(":", 1)[0] not in allowed]
    assert not offenders, "\n".join(offenders)
