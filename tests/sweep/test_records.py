"""The records' JSON codec: strict JSON both ways, and every older writer's form read back."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arte.core.errors import InputError
from arte.sweep.records import (
    MAX_DEPTH,
    dumps,
    number,
    numbers,
    to_json,
    write_record,
)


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


# -- what cannot be written exactly is refused (issue 31) --------------------------------------


def test_an_integer_beyond_a_float_is_refused_not_inf():
    with pytest.raises(InputError, match=r"too large for a float"):
        number(10**400)
    with pytest.raises(InputError, match=r"\$\.n: an integer too large for a float"):
        dumps({"n": 10**400})
    assert number(2**63 - 1) == float(2**63 - 1)  # a seed's range reads back
    assert json.loads(dumps({"seed": 2**63 - 1}))["seed"] == 2**63 - 1


def _nested(depth: int) -> list:
    value: list = []
    for _ in range(depth):
        value = [value]
    return value


def test_nesting_deeper_than_the_limit_is_refused():
    assert json.loads(dumps(_nested(MAX_DEPTH - 1))) == _nested(MAX_DEPTH - 1)  # MAX_DEPTH lists
    for depth in (MAX_DEPTH, 900):  # MAX_DEPTH + 1 lists, and the 900
        with pytest.raises(InputError, match=rf"nested deeper than {MAX_DEPTH} levels"):
            dumps(_nested(depth))
    with pytest.raises(InputError, match=r"nested deeper"):
        to_json({"a": _nested(900)})


def test_a_cycle_is_refused_and_named():
    loop: dict = {"runs": [1, 2]}
    loop["runs"].append(loop)
    with pytest.raises(InputError, match=r"\$\.runs\[2\] is a cycle: it holds \$ itself"):
        dumps(loop)
    shared = [1.0]
    assert to_json({"a": shared, "b": shared}) == {"a": [1.0], "b": [1.0]}  # shared, no cycle


def test_keys_that_collide_as_strings_are_refused():
    with pytest.raises(InputError, match=r"keys 1 and '1' both write as \"1\""):
        dumps({1: "a", "1": "b"})
    with pytest.raises(InputError, match=r"\$\.x: keys"):
        to_json({"x": {(1, 2): 0, "(1, 2)": 1}})
    assert to_json({1: "a", 2: "b"}) == {"1": "a", "2": "b"}


def test_a_value_that_is_no_json_is_refused_before_writing(tmp_path):
    path = tmp_path / "r.json"
    write_record(path, {"ok": 1.5, "nan": math.nan})
    before = path.read_text()
    for bad in ({"x": object()}, {"n": 10**400}, _nested(900)):
        with pytest.raises(InputError):
            write_record(path, bad)
        assert path.read_text() == before  # the old record whole, no temporary left
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
    assert json.loads(before) == {"ok": 1.5, "nan": None}
