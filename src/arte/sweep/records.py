"""The one JSON codec of the studies' records and reports: NaN and infinities in strict JSON,
and every typed record to JSON and back from its dataclass fields.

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

Typed records (issue 32). A study's record is a dataclass (or a NamedTuple, as
`metrics.stats.Interval`), and its JSON is derived from its fields once, here, not written by
hand per class:

- `encode(record)` is `to_json` that also writes records: each field under its name, in the
  fields' order, with a nested record as an object (`to_json` itself leaves a NamedTuple a
  list, as the reports have always written theirs); `decode(cls, data)` reads it back driven by
  the fields' type hints (`typing.get_type_hints`): `float` through `number` (so `null` is NaN),
  `X | None` (`null` is None, not NaN), `int`, `bool`, `str`, `tuple[X, ...]`, `tuple[X, Y]`,
  `list[X]`, `dict[str, X]` (and `dict[int, X]`, keys written as strings), nested records, a
  union of records (the first alternative that reads), `np.ndarray` (float64 through `number`,
  or bool when every element is a boolean), and `JsonValue` (any JSON, as it is). A key the
  record has no field for is ignored (the store's envelope, derived figures); a field missing
  from the JSON is an error unless it has a default, which it then takes. Every refusal is one
  InputError naming the field (`env1-eru-t2.costmap.final: no 'pred'`).
- Where a record's JSON genuinely differs from its fields, the field says so in its metadata,
  `dataclasses.field(metadata=codec(...))`: `key=` (written under another name), `omit_none`
  (written absent when None, and None when absent: the fields older records lack; a value
  that is there reads as the type without None, so a float's null is NaN), `inline`
  (a nested record's keys written into this object, e.g. the run after the store's envelope),
  `skip` (never written; its default when read). Figures computed from the fields (a precision,
  a mean) that a report shows beside them are the class's `JSON_DERIVED` mapping, JSON key to
  attribute: written after the fields, ignored when read.
- `Record` is the mixin of a study's record classes: `rec.to_json()` and `Cls.from_json(data)`
  are `encode` and `decode`, implemented once here. A mixin rather than only the two functions
  because every study, report and test already calls records that way (`StoredRun.from_json`,
  `run.to_json()`), and `from_json` is typed to return its own class. `decode(cls, data)` and
  `encode(obj)` serve records that are not `Record`s (`Interval`, a spec, `evaluate.CaseResult`,
  which writes only some of its fields: `only=`).

`JsonValue` / `JsonObject` type JSON that is genuinely untyped (a spec's identity, a report's
document); a record a report reads is a typed record instead.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Self, TypeAlias, TypeVar

import numpy as np

from arte.core.errors import InputError, short_repr
from arte.core.io import atomic_write_text, json_walk

if TYPE_CHECKING:
    JsonValue: TypeAlias = (
        bool | int | float | str | list["JsonValue"] | dict[str, "JsonValue"] | None
    )
    """Any JSON value (recursive)."""
else:
    # typing cannot evaluate a recursive alias at run time before Python 3.12: there it is Any,
    # which `decode` reads as any JSON value, as it is
    JsonValue = Any
JsonObject: TypeAlias = dict[str, JsonValue]
"""A JSON object."""

T = TypeVar("T")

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


def number(value: object) -> float:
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


def numbers(values: Iterable[object]) -> np.ndarray:
    """`number` of each value, as a float64 array."""
    return np.array([number(v) for v in values], dtype=np.float64)


# --------------------------------------------------------------------------------------------
# typed records


@dataclass(frozen=True, slots=True)
class Codec:
    """How one field of a record is written and read, where it is not by its name and type
    (`codec`)."""

    key: str | None = None
    omit_none: bool = False
    inline: bool = False
    skip: bool = False


_META = "arte.sweep.records"


def codec(
    key: str | None = None, *, omit_none: bool = False, inline: bool = False, skip: bool = False
) -> dict[str, Codec]:
    """A field's metadata for the codec (`dataclasses.field(metadata=codec(...))`):

    Args:
        key: the JSON key it is written under (default: the field's name).
        omit_none: written absent when None, and None when absent (a field older records lack);
            a value that is there reads as the type without None (a float's null is NaN).
        inline: the field is a record (or a union of records) whose keys are written into this
            object, not under a key of their own.
        skip: never written, its default when read (a cache folder, a picture).
    """
    if inline and (key is not None or omit_none):
        raise TypeError("an inline field has no key of its own")
    return {_META: Codec(key, omit_none, inline, skip)}


@dataclass(frozen=True, slots=True)
class _Slot:
    name: str
    key: str
    hint: Any
    codec: Codec
    required: bool


def _is_record_type(cls: object) -> bool:
    return isinstance(cls, type) and (
        dataclasses.is_dataclass(cls) or (issubclass(cls, tuple) and hasattr(cls, "_fields"))
    )


_SLOTS: dict[type, tuple[_Slot, ...]] = {}


def _slots(cls: type) -> tuple[_Slot, ...]:
    """The fields of a record class as the codec reads and writes them (once per class)."""
    if cls not in _SLOTS:
        _SLOTS[cls] = _find_slots(cls)
    return _SLOTS[cls]


def _find_slots(cls: type) -> tuple[_Slot, ...]:
    hints = typing.get_type_hints(cls)
    if dataclasses.is_dataclass(cls):
        out = []
        for f in dataclasses.fields(cls):
            c = f.metadata.get(_META, Codec())
            if not f.init and not c.skip:
                raise TypeError(f"{cls.__name__}.{f.name}: a field not set by __init__ is skip")
            has_default = (
                f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            )
            required = not (has_default or c.omit_none or c.skip)
            out.append(_Slot(f.name, c.key or f.name, hints[f.name], c, required))
        return tuple(out)
    defaults = getattr(cls, "_field_defaults", {})
    return tuple(
        _Slot(n, n, hints[n], Codec(), n not in defaults)
        for n in cls._fields  # type: ignore[attr-defined]
    )


def _derived(cls: type) -> Mapping[str, str]:
    derived: Mapping[str, str] = getattr(cls, "JSON_DERIVED", {})
    return derived


def _is_record(value: object) -> bool:
    return _is_record_type(type(value))


def _as_object(
    value: object, only: Sequence[str] | None = None, out: dict[str, object] | None = None
) -> dict[str, object]:
    """A record as a mapping of its JSON keys to its values (not yet JSON: `encode` walks
    them)."""
    out = {} if out is None else out
    for s in _slots(type(value)):
        if s.codec.skip or (only is not None and s.name not in only):
            continue
        v = getattr(value, s.name)
        if s.codec.inline:
            if v is not None:
                if not _is_record(v):
                    raise InputError(f"{type(value).__name__}.{s.name}: an inline field that is "
                                     f"not a record ({type(v).__name__})")  # fmt: skip
                _as_object(v, out=out)
            continue
        if v is None and s.codec.omit_none:
            continue
        if s.key in out:
            raise InputError(f"{type(value).__name__}: two fields write as {s.key!r}")
        out[s.key] = v
    for key, attr in _derived(type(value)).items():
        out[key] = getattr(value, attr)
    return out


def _prepare(value: object) -> object:
    if _is_record(value):
        return _as_object(value)
    return _array_as_list(value)


def encode(value: object, only: Sequence[str] | None = None) -> JsonValue:
    """`to_json` that also writes records (dataclasses, NamedTuples) as JSON objects, by their
    fields and codec metadata (the module docstring); `only`: of the top record, only these
    fields."""
    if only is not None:
        value = _as_object(value, only)
    out: JsonValue = json_walk(
        value, _leaf, key=lambda k, at: str(k), max_depth=MAX_DEPTH, prepare=_prepare
    )
    return out


def encode_object(value: object, only: Sequence[str] | None = None) -> JsonObject:
    """`encode` of a record, which is a JSON object."""
    out = encode(value, only)
    if not isinstance(out, dict):
        raise InputError(f"a {type(value).__name__} is not a record")
    return out


def _default_where(cls: type, data: object) -> str:
    """A stored record is named by its key (the store's envelope), another by its class."""
    if isinstance(data, Mapping) and isinstance(data.get("key"), str):
        return str(data["key"])
    return cls.__name__


def decode(
    cls: type[T], data: object, where: str | None = None, only: Sequence[str] | None = None
) -> T:
    """The record of class `cls` that `encode` wrote as `data` (or an older writer: the
    module docstring); InputError naming the record (`where`: its key, or its class) and the
    field that is not one. `only`: read only these fields (the rest at their defaults)."""
    return _record(cls, data, where or _default_where(cls, data), only)


def _record(cls: type[T], data: object, where: str, only: Sequence[str] | None = None) -> T:
    if not isinstance(data, Mapping):
        raise InputError(f"{where}: {short_repr(data)} is not a JSON object")
    values: dict[str, object] = {}
    for s in _slots(cls):
        if s.codec.skip or (only is not None and s.name not in only):
            continue
        if s.codec.inline:
            values[s.name] = _read(s.hint, data, where)
        elif s.key in data:
            hint = _present(s.hint) if s.codec.omit_none else s.hint
            values[s.name] = _read(hint, data[s.key], f"{where}.{s.key}")
        elif s.codec.omit_none:
            values[s.name] = None
        elif s.required:
            raise InputError(f"{where}: no {s.key!r}")
    return cls(**values)


def _present(hint: Any) -> Any:
    """`X | None` without None: how an `omit_none` field's value reads when it is there (None
    is its absence, so a `float`'s null is NaN)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = tuple(a for a in args if a is not type(None))
        return rest[0] if len(rest) == 1 else typing.Union[rest]  # noqa: UP007
    return hint


def _read(hint: Any, v: object, where: str) -> Any:
    """`v` (JSON) read as a value of type `hint`."""
    if hint is Any or hint is object:
        return v
    if hint is float:
        try:
            return number(v)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    if hint is bool:
        if not isinstance(v, bool):
            raise InputError(f"{where}: {short_repr(v)} is not a boolean")
        return v
    if hint is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"{where}: {short_repr(v)} is not an integer")
        return v
    if hint is str:
        if not isinstance(v, str):
            raise InputError(f"{where}: {short_repr(v)} is not a string")
        return v
    if hint is type(None):
        if v is not None:
            raise InputError(f"{where}: {short_repr(v)} is not null")
        return None
    if hint is np.ndarray or typing.get_origin(hint) is np.ndarray:
        return _array(v, where)
    if _is_record_type(hint):
        return _record(hint, v, where)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union or origin is types.UnionType:
        return _union(args, v, where)
    if origin is tuple or origin is list:
        if not isinstance(v, list | tuple):
            raise InputError(f"{where}: {short_repr(v)} is not a list")
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            items = [_read(args[0], x, f"{where}[{i}]") for i, x in enumerate(v)]
        else:
            if len(v) != len(args):
                raise InputError(f"{where}: {len(v)} values, not {len(args)}")
            items = [
                _read(a, x, f"{where}[{i}]") for i, (a, x) in enumerate(zip(args, v, strict=True))
            ]
        return items if origin is list else tuple(items)
    if origin is dict or origin is Mapping:
        if not isinstance(v, Mapping):
            raise InputError(f"{where}: {short_repr(v)} is not a JSON object")
        return {_key(args[0], k, where): _read(args[1], x, f"{where}.{k}") for k, x in v.items()}
    raise TypeError(f"{where}: the records' codec cannot read a {hint!r}")


def _union(args: tuple[Any, ...], v: object, where: str) -> Any:
    if v is None and type(None) in args:
        return None
    alternatives = [a for a in args if a is not type(None)]
    errors = []
    for a in alternatives:
        try:
            return _read(a, v, where)
        except InputError as exc:
            errors.append(str(exc))
    if len(errors) == 1:
        raise InputError(errors[0])
    names = " or ".join(getattr(a, "__name__", repr(a)) for a in alternatives)
    raise InputError(f"{where}: not a {names} ({'; '.join(errors)})")


def _key(hint: Any, k: object, where: str) -> Any:
    if hint is int:
        try:
            return int(str(k))
        except ValueError:
            raise InputError(f"{where}: the key {short_repr(k)} is not an integer") from None
    return str(k)


def _array(v: object, where: str) -> np.ndarray:
    """A (nested) JSON list as an array: bool when every element is a boolean, else float64
    through `number`."""
    flat: list[object] = []

    def walk(x: object, depth: int) -> None:
        if isinstance(x, list | tuple):
            if depth >= MAX_DEPTH:
                raise InputError(f"{where}: nested deeper than {MAX_DEPTH} levels")
            for y in x:
                walk(y, depth + 1)
        else:
            flat.append(x)

    if not isinstance(v, list | tuple):
        raise InputError(f"{where}: {short_repr(v)} is not a list")
    walk(v, 0)
    if flat and all(isinstance(x, bool) for x in flat):
        kind: type = bool
        convert: Any = bool
    else:
        kind, convert = np.float64, number

    def build(x: object) -> object:
        return [build(y) for y in x] if isinstance(x, list | tuple) else convert(x)

    try:
        return np.array(build(v), dtype=kind)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    except ValueError as exc:  # a ragged list
        raise InputError(f"{where}: not an array ({exc})") from None


class Record:
    """The mixin of a study's record classes (dataclasses): `to_json` and `from_json` by the
    codec, from the fields (the module docstring)."""

    __slots__ = ()
    JSON_DERIVED: ClassVar[Mapping[str, str]] = {}
    """{JSON key: attribute} of figures written after the fields and ignored when read."""

    def to_json(self) -> JsonObject:
        """The record as JSON (`encode`)."""
        return encode_object(self)

    @classmethod
    def from_json(cls, data: object, where: str | None = None) -> Self:
        """The record `to_json` (or an older writer) wrote (`decode`)."""
        return decode(cls, data, where)


__all__ = [
    "MAX_DEPTH",
    "Codec",
    "JsonObject",
    "JsonValue",
    "Record",
    "codec",
    "decode",
    "dumps",
    "encode",
    "encode_object",
    "number",
    "numbers",
    "to_json",
    "write_record",
]
