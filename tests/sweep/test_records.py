"""The records' JSON codec: strict JSON both ways, and every older writer's form read back."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import ClassVar, NamedTuple

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arte.core.errors import InputError
from arte.sweep.records import (
    MAX_DEPTH,
    Record,
    codec,
    decode,
    dumps,
    encode,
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


# -- typed records: one codec from the dataclass fields (issue 32) ----------------------------


@dataclass(frozen=True, slots=True)
class _Point(Record):
    x: float
    y: float


@dataclass(frozen=True, slots=True)
class _Band(Record):
    level: float
    cells: tuple[tuple[float, ...], ...]


@dataclass(frozen=True, slots=True)
class _Other(Record):
    level: str
    flag: bool


@dataclass(frozen=True, slots=True)
class _Run(Record):
    JSON_DERIVED: ClassVar[Mapping[str, str]] = {"spread": "spread"}

    version: int
    name: str
    cost: float
    maybe: float | None
    pair: tuple[float, int]
    costs: tuple[float, ...]
    path: list[_Point]
    by_seed: dict[int, float]
    bands: dict[str, _Band]
    body: _Band | _Other = field(metadata=codec(inline=True))
    renamed: float = field(default=0.0, metadata=codec(key="lambda"))
    added: _Point | None = field(default=None, metadata=codec(omit_none=True))
    late: float | None = field(default=None, metadata=codec(omit_none=True))
    cache: str = field(default="runs/cache", metadata=codec(skip=True))
    note: str = "none"

    @property
    def spread(self) -> float:
        return self.costs[0] - self.costs[1]


def _run(**changes: object) -> _Run:
    run = _Run(
        version=1,
        name="a",
        cost=math.nan,
        maybe=None,
        pair=(math.inf, 3),
        costs=(1.0, -math.inf, math.nan),
        path=[_Point(0.0, math.inf)],
        by_seed={10: 0.5, 11: math.nan},
        bands={"road": _Band(math.inf, ((1.0, math.nan), ()))},
        body=_Band(2.0, ((math.nan,),)),
        cache="/tmp/elsewhere",
    )
    return replace(run, **changes)


def _same(a: object, b: object) -> bool:
    """Equal, NaN equal to NaN (records hold NaN)."""
    return dumps(encode(a), indent=None) == dumps(encode(b), indent=None)


def test_a_record_is_written_from_its_fields_in_their_order():
    doc = _run().to_json()
    assert doc == {
        "version": 1,
        "name": "a",
        "cost": None,  # NaN
        "maybe": None,  # None
        "pair": ["inf", 3],
        "costs": [1.0, "-inf", None],
        "path": [{"x": 0.0, "y": "inf"}],
        "by_seed": {"10": 0.5, "11": None},
        "bands": {"road": {"level": "inf", "cells": [[1.0, None], []]}},
        "level": 2.0,  # inline: the body's fields in this object
        "cells": [[None]],
        "lambda": 0.0,  # key=
        "note": "none",  # no "added" (omit_none), no "cache" (skip)
        "spread": "inf",  # JSON_DERIVED, after the fields
    }
    assert list(doc)[:3] == ["version", "name", "cost"] and list(doc)[-1] == "spread"
    assert dumps(doc)  # strict JSON


def test_a_record_reads_back_what_it_wrote():
    for run in (_run(), _run(added=_Point(1.0, -2.0), maybe=0.25), _run(body=_Other("x", True))):
        back = _Run.from_json(json.loads(dumps(run.to_json())))
        assert _same(back, run) and back.to_json() == run.to_json()
        assert back.cache == "runs/cache"  # skip: never written, its default when read
    back = _Run.from_json(json.loads(dumps(_run().to_json())))
    assert math.isnan(back.cost) and back.maybe is None  # null: NaN for a float, None for X | None
    assert back.pair == (math.inf, 3) and type(back.pair[1]) is int
    assert back.costs[:2] == (1.0, -math.inf) and math.isnan(back.costs[2])
    assert back.path == [_Point(0.0, math.inf)] and isinstance(back.path, list)
    assert list(back.by_seed) == [10, 11] and back.bands["road"].cells[1] == ()
    assert isinstance(back.body, _Band) and back.added is None


def test_older_forms_of_a_record_read_back():
    doc = _run().to_json()
    # a field added since (omit_none) and fields with defaults may be absent
    old = {k: v for k, v in doc.items() if k not in ("lambda", "note")}
    back = _Run.from_json(old)
    assert back.renamed == 0.0 and back.note == "none" and back.added is None
    # the store's envelope and derived figures are ignored; non-strict literals are numbers
    text = json.dumps({**doc, "key": "k", "spec": {}, "cost": math.inf})
    assert "Infinity" in text and _Run.from_json(json.loads(text)).cost == math.inf
    # an omit_none float that is there reads as a float: its null is NaN, written back null
    late = _Run.from_json({**doc, "late": None})
    assert math.isnan(late.late) and late.to_json()["late"] is None
    assert "late" not in _Run.from_json(doc).to_json()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("name"), "run-1: no 'name'"),
        (lambda d: d.update(version="1"), "run-1.version: '1' is not an integer"),
        (lambda d: d.update(version=True), "run-1.version: True is not an integer"),
        (lambda d: d.update(cost="high"), "run-1.cost: 'high' is not a number"),
        (lambda d: d.update(costs=[1.0, [2.0]]), r"run-1.costs\[1\]: \[2.0\] is not a number"),
        (lambda d: d.update(pair=[1.0]), "run-1.pair: 1 values, not 2"),
        (lambda d: d["path"][0].pop("y"), r"run-1.path\[0\]: no 'y'"),
        (lambda d: d.update(by_seed={"ten": 1.0}), "run-1.by_seed: the key 'ten' is not an"),
        (lambda d: d["bands"].update(road=[]), r"run-1.bands.road: \[\] is not a JSON object"),
        (lambda d: d.pop("level"), "run-1: not a _Band or _Other"),
    ],
)
def test_a_record_that_is_not_one_is_refused_naming_the_field(change, message):
    doc = json.loads(dumps({**_run().to_json(), "key": "run-1"}))
    change(doc)
    with pytest.raises(InputError, match=message):
        _Run.from_json(doc)
    with pytest.raises(InputError, match=r"_Point: \[1.0\] is not a JSON object"):
        _Point.from_json([1.0])


class Interval(NamedTuple):
    estimate: float
    low: float
    high: float


def test_namedtuples_and_arrays_in_records():
    @dataclass
    class Case:
        iv: Interval
        places: np.ndarray
        lethal: dict[str, np.ndarray]
        shown: tuple[float, ...] = ()

    case = Case(
        Interval(0.5, math.nan, math.inf),
        np.array([[0.0, 1.0], [np.nan, np.inf]]),
        {"mean": np.array([True, False])},
        (1.0,),
    )
    doc = encode(case, only=("iv", "places", "lethal"))
    assert doc == {
        "iv": {"estimate": 0.5, "low": None, "high": "inf"},
        "places": [[0.0, 1.0], [None, "inf"]],
        "lethal": {"mean": [True, False]},
    }
    back = decode(Case, json.loads(dumps(doc)))
    assert isinstance(back.iv, Interval) and back.iv[0] == 0.5 and math.isnan(back.iv.low)
    assert back.places.dtype == np.float64 and back.places.shape == (2, 2)
    assert np.array_equal(back.places, case.places, equal_nan=True)
    assert back.lethal["mean"].dtype == np.bool_ and back.shown == ()
