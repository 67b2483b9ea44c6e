"""The one JSON codec of the studies' records and reports: NaN and infinities in strict JSON.

JSON has no NaN or infinity, and a study's numbers hold both (a Spearman of a constant
prediction is NaN, a place the robot cannot cross costs +inf). Every record and report a study
writes goes through `to_json`, and every number read back through `number` / `numbers`:

- NaN is written as `null`, +inf as the string `"inf"`, -inf as `"-inf"`;
- numpy scalars and arrays become Python numbers and lists, tuples become lists, mapping keys
  become strings.

This is Table II's convention since its first records (results/table2_v22), and it keeps
+inf apart from NaN. Reading accepts every form the studies have written: `null`, `"inf"`,
`"-inf"`, `"nan"`, and the non-strict `NaN` / `Infinity` literals that Python's `json` writes
by default (the sweep engine's run records of Table III and terrain-OCL hold those), so every
old file stays readable.

What cannot be written exactly is refused with one InputError naming where it lies (`$.runs[2]`)
before any text is made, so no record is ever half-written (`write_record` writes through a
temporary file and a rename): an integer beyond a float's range (a reader taking JSON numbers as
doubles, `number` included, would make it inf), nesting deeper than `MAX_DEPTH` containers, a
container that holds itself (a cycle), two keys that write as one string (`1` and `"1"`), and a
value of no JSON type.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import InputError, short_repr
from arte.core.io import atomic_write_text, json_walk

_SPECIAL = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}

MAX_DEPTH = 64
"""Most levels of containers (mappings, lists, arrays) a record may nest: far above any study's
record (a handful), and far below Python's recursion limit."""

_FLOAT_MAX = int(sys.float_info.max)


def _int(value: int, where: str) -> int:
    if abs(value) > _FLOAT_MAX:
        raise InputError(
            f"{where}: an integer too large for a float ({short_repr(value)}): a reader of JSON "
            f"numbers as doubles would make it inf"
        )
    return value


def to_json(value: Any) -> Any:
    """`value` in strict-JSON types: NaN -> None, ±inf -> "inf"/"-inf", numpy to Python,
    tuples to lists, mapping keys to strings (see the module docstring). InputError for what
    cannot be written exactly: an integer beyond a float, nesting deeper than `MAX_DEPTH`, a
    cycle, keys that collide as strings."""
    return json_walk(
        value, _leaf, key=lambda k, at: str(k), max_depth=MAX_DEPTH, prepare=_array_as_list
    )


def _array_as_list(value: Any) -> Any:
    """numpy arrays to Python lists (the array is one level, as its list)."""
    return value.tolist() if isinstance(value, np.ndarray) else value


def _leaf(value: Any, where: str) -> Any:
    """`to_json` of a value that is not a container, found at `where`."""
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, int):
        return _int(value, where)
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return value


def dumps(value: Any, indent: int | None = 1) -> str:
    """`value` through `to_json` as strict JSON text (the form every study writes to disk);
    InputError for what cannot be written exactly (see `to_json`) or is of no JSON type."""
    doc = to_json(value)
    try:
        return json.dumps(doc, indent=indent, allow_nan=False)
    except TypeError as exc:  # a value of no JSON type (to_json leaves those as they are)
        raise InputError(f"cannot write a record as JSON: {exc}") from None


def write_record(path: str | os.PathLike[str], value: Any, indent: int | None = 1) -> Path:
    """Write `dumps(value, indent)` to `path` atomically: the text is whole before the file is
    touched, and a temporary file renamed onto `path` leaves the old record or the new one."""
    return atomic_write_text(path, dumps(value, indent=indent))


def number(value: Any) -> float:
    """A number as `to_json` (or an older writer) left it, back as a float: None -> NaN,
    "inf" / "-inf" / "nan" -> the float; InputError for anything that is not a number."""
    if value is None:
        return math.nan
    if isinstance(value, str):
        try:
            return _SPECIAL[value]
        except KeyError:
            raise InputError(f"{short_repr(value)} is not a number of a record") from None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{short_repr(value)} is not a number of a record")
    if isinstance(value, int) and abs(value) > _FLOAT_MAX:
        raise InputError(f"{short_repr(value)} is too large for a float (a number of a record)")
    return float(value)


def numbers(values: Iterable[Any]) -> np.ndarray:
    """`number` of each value, as a float64 array."""
    return np.array([number(v) for v in values], dtype=np.float64)


__all__ = ["MAX_DEPTH", "dumps", "number", "numbers", "to_json", "write_record"]
