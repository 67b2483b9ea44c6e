"""The records' JSON codec: strict JSON both ways, and every older writer's form read back."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arte.core.errors import InputError
from arte.experiments.data.records import dumps, number, numbers, to_json


def test_nan_and_infinities_are_written_as_null_and_strings():
    doc = {"a": math.nan, "b": (math.inf, -math.inf, 1.5), 3: np.float32(2.0)}
    assert to_json(doc) == {"a": None, "b": ["inf", "-inf", 1.5], "3": 2.0}
    assert dumps(doc, indent=None) == '{"a": null, "b": ["inf", "-inf", 1.5], "3": 2.0}'


def test_numpy_values_become_python_ones():
    out = to_json({"x": np.arange(3), "f": np.array([0.5, np.nan]), "t": np.bool_(True)})
    assert out == {"x": [0, 1, 2], "f": [0.5, None], "t": True}
    assert type(out["x"][0]) is int and type(out["t"]) is bool


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True)))
def test_numbers_read_back_what_was_written(values):
    back = numbers(json.loads(dumps(values)))
    assert np.array_equal(back, np.array(values, dtype=np.float64), equal_nan=True)


def test_older_forms_read_back():
    # the non-strict literals Python's json writes by default, and a "nan" string
    assert np.array_equal(
        numbers(json.loads('[NaN, Infinity, -Infinity, "nan", 2]')),
        [math.nan, math.inf, -math.inf, math.nan, 2.0],
        equal_nan=True,
    )


@pytest.mark.parametrize("bad", ["high", True, [1.0], {"a": 1}])
def test_a_value_that_is_no_number_is_refused(bad):
    with pytest.raises(InputError, match="not a number"):
        number(bad)
