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
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from arte.core.errors import InputError

_SPECIAL = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def to_json(value: Any) -> Any:
    """`value` in strict-JSON types: NaN -> None, ±inf -> "inf"/"-inf", numpy to Python,
    tuples to lists, mapping keys to strings (see the module docstring)."""
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return value


def dumps(value: Any, indent: int | None = 1) -> str:
    """`value` through `to_json` as strict JSON text (the form every study writes to disk)."""
    return json.dumps(to_json(value), indent=indent, allow_nan=False)


def number(value: Any) -> float:
    """A number as `to_json` (or an older writer) left it, back as a float: None -> NaN,
    "inf" / "-inf" / "nan" -> the float; InputError for anything that is not a number."""
    if value is None:
        return math.nan
    if isinstance(value, str):
        try:
            return _SPECIAL[value]
        except KeyError:
            raise InputError(f"{value!r} is not a number of a record") from None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{value!r} is not a number of a record")
    return float(value)


def numbers(values: Iterable[Any]) -> np.ndarray:
    """`number` of each value, as a float64 array."""
    return np.array([number(v) for v in values], dtype=np.float64)


__all__ = ["dumps", "number", "numbers", "to_json"]
