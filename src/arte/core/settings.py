"""Frozen config dataclasses from and to plain mappings (a YAML file, ROS parameters).

`from_mapping(ArteConfig, {"method": "er", "costmap": {"patch_m": 0.5}})` starts from the
defaults and replaces only what the mapping names, nested dataclasses included; an unknown key,
or a value of the wrong type, is a ConfigError that names it and what is allowed. The
dataclasses' own checks (`__post_init__`) then run as usual.

`load_settings_file(path)` reads a YAML settings file for the CLI: UTF-8 only (a UTF-16 or
Latin-1 file is one ConfigError saying so), numbers as YAML 1.2 reads them (`1e6`, `1e-3`,
`-2E+5` are floats; PyYAML's YAML 1.1 rules need a dot and would read them as strings).
"""

from __future__ import annotations

import dataclasses
import functools
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, Union

from arte.core.errors import ConfigError

T = TypeVar("T")


def _convert(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is Any:
        return value
    if origin in (Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: got {value!r}")
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"{where}: expected a mapping of {hint.__name__} fields, got {value!r}"
            )
        return from_mapping(hint, value, where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(
            _convert(v, a, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if typing.get_origin(hint) is typing.Literal:
        if value not in typing.get_args(hint):
            raise ConfigError(
                f"{where}: expected one of {list(typing.get_args(hint))}, got {value!r}"
            )
        return value
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, name: str | None = None) -> T:
    """An instance of the dataclass `cls`: its defaults, with the fields `data` names replaced
    (nested dataclasses from nested mappings, each starting from its parent's default).
    ConfigError for an unknown key or a bad value."""
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass")
    try:
        base = cls()
    except TypeError as exc:
        raise TypeError(f"{cls.__name__} needs defaults for every field: {exc}") from None
    return merge(base, data, name)


def merge(base: T, data: Mapping[str, Any] | None, name: str | None = None) -> T:
    """`base` with the fields `data` names replaced, recursively (see `from_mapping`)."""
    cls = type(base)
    where = name or cls.__name__
    if data is not None and not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of settings, got {data!r}")
    data = dict(data or {})
    fields = {f.name for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ConfigError(f"{where}: unknown setting(s) {unknown}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            kwargs[key] = merge(current, value, f"{where}.{key}")
        else:
            kwargs[key] = _convert(value, hints[key], f"{where}.{key}")
    try:
        return dataclasses.replace(base, **kwargs)  # type: ignore[type-var]
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def to_mapping(obj: object) -> dict[str, Any]:
    """The fields of a dataclass instance as plain values (tuples as lists), nested: what a
    YAML file or `rosparam` holds."""
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise TypeError(f"{obj!r} is not a dataclass instance")
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            out[f.name] = to_mapping(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


# YAML 1.2's core schema reads a number with an exponent as a float whether or not it has a
# dot; YAML 1.1 (PyYAML's) needs the dot. Integers are resolved first, so `12` stays an int.
_FLOAT_EXP = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


@functools.cache
def settings_loader() -> type:
    """PyYAML's SafeLoader with YAML 1.2's float rule added (see the module docstring)."""
    import yaml

    class SettingsLoader(yaml.SafeLoader):
        """SafeLoader reading `1e6` as a float."""

    SettingsLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float", _FLOAT_EXP, list("-+.0123456789")
    )
    return SettingsLoader


def _decode(raw: bytes, where: str) -> str:
    """`raw` as UTF-8 text (a UTF-8 BOM dropped); ConfigError naming the encoding it seems to
    be in otherwise."""
    for bom, name in _BOMS:
        if raw.startswith(bom):
            raise ConfigError(
                f"{where}: the file is {name} (it starts with a {name} byte-order mark); "
                f"save it as UTF-8"
            )
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    nul = raw.find(b"\x00")
    if nul >= 0:  # a UTF-8 text file holds no NUL; UTF-16 text is full of them
        raise ConfigError(
            f"{where}: the file is not UTF-8 text (a NUL byte at offset {nul}: UTF-16 "
            f"without a byte-order mark?); save it as UTF-8"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{where}: the file is not UTF-8 (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}: Latin-1 or another 8-bit encoding?); save it as UTF-8"
        ) from None


def parse_settings(text: str, where: str = "settings") -> dict[str, Any]:
    """A YAML mapping of settings from `text` (empty: no settings); ConfigError, one line, for
    what is not YAML or not a mapping."""
    import yaml

    if "\x00" in text:
        raise ConfigError(f"{where}: the text holds NUL characters (not a YAML file)")
    try:
        data = yaml.load(text, Loader=settings_loader())  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        text_ = problem if problem else " ".join(str(exc).split())
        raise ConfigError(f"{where}: not YAML{at}: {text_}") from None
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested too deeply") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of settings, got {type(data).__name__}")
    return data


def load_settings_file(path: str | Path, option: str = "--config") -> dict[str, Any]:
    """The settings mapping of a YAML file (see `parse_settings`), named `option PATH` in
    its errors (ConfigError, one line): unreadable, not UTF-8, not YAML, not a mapping."""
    p = Path(path)
    where = f"{option} {p}"
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read ({exc.strerror or exc})") from None
    return parse_settings(_decode(raw, where), where)
