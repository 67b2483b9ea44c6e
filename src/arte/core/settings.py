"""Frozen config dataclasses from and to plain mappings (a YAML file, ROS parameters).

`from_mapping(ArteConfig, {"method": "er", "costmap": {"patch_m": 0.5}})` starts from the
defaults and replaces only what the mapping names, nested dataclasses included; an unknown key,
or a value of the wrong type, is a ConfigError that names it and what is allowed. The
dataclasses' own checks (`__post_init__`) then run as usual.

`load_settings_file(path)` reads a YAML settings file for the CLI: UTF-8 only (a UTF-16 or
Latin-1 file is one ConfigError saying so), numbers as YAML 1.2 reads them (`1e6`, `1e-3`,
`-2E+5` are floats; PyYAML's YAML 1.1 rules need a dot and would read them as strings), and
bounded (issue 31): at most `MAX_SETTINGS_BYTES` (1 MiB) read, at most `MAX_ALIASES` aliases
expanding to `MAX_ALIAS_NODES` values in all (a "billion laughs" file is refused at its line
before anything is expanded), no recursive alias, no duplicate key (refused at the second's
line). Error messages print a value cut to `arte.core.errors.SHOWN_CHARS` characters.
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

from arte.core.errors import ConfigError, short_repr
from arte.core.limits import format_bytes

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
        raise ConfigError(errors[0] if errors else f"{where}: got {short_repr(value)}")
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"{where}: expected a mapping of {hint.__name__} fields, got {short_repr(value)}"
            )
        return from_mapping(hint, value, where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {short_repr(value)}")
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
            raise ConfigError(f"{where}: expected true or false, got {short_repr(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {short_repr(value)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {short_repr(value)}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {short_repr(value)}")
        return value
    if typing.get_origin(hint) is typing.Literal:
        if value not in typing.get_args(hint):
            raise ConfigError(
                f"{where}: expected one of {list(typing.get_args(hint))}, got {short_repr(value)}"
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
        raise ConfigError(f"{where}: expected a mapping of settings, got {short_repr(data)}")
    data = dict(data or {})
    fields = {f.name for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ConfigError(
            f"{where}: unknown setting(s) {short_repr(unknown)}; known: {sorted(fields)}"
        )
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
    except ConfigError as exc:
        # a dataclass's own check may print a value whole (`unknown method 'qqq...'`): a value
        # from a file is bounded here, whatever the check wrote
        if len(str(exc)) <= MAX_MESSAGE_CHARS:
            raise
        raise ConfigError(_cut(str(exc))) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(_cut(f"{where}: {exc}")) from None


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


MAX_SETTINGS_BYTES = 2**20
"""Largest settings file (or text) read: 1 MiB, far above any settings file, and read as at
most this many bytes plus one, so `/dev/zero` or an endless FIFO ends at once."""

MAX_ALIASES = 100
"""Most YAML aliases (`*name`) a settings document may use."""

MAX_ALIAS_NODES = 10_000
"""Most values the aliases of a settings document may expand to, in all (a "billion laughs"
file of a few hundred bytes expands to hundreds of millions of values: it is refused at the
alias that crosses this, before anything is expanded)."""

MAX_MESSAGE_CHARS = 400
"""Longest error message a dataclass check may give for a value from a settings mapping; a
longer one (a check that printed a huge value whole) is cut to this."""


def _cut(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


@functools.cache
def settings_loader() -> type:
    """PyYAML's SafeLoader with YAML 1.2's float rule added (see the module docstring), and
    bounded: at most `MAX_ALIASES` aliases expanding to `MAX_ALIAS_NODES` values in all, no
    recursive alias, no duplicate key, no integer too long for Python to read. Each refusal
    is a `yaml.MarkedYAMLError` at the offending line (`parse_settings` words it)."""
    import yaml

    class LimitError(yaml.MarkedYAMLError):
        """A settings file that is YAML but goes past a limit (not a syntax error)."""

    class SettingsLoader(yaml.SafeLoader):
        """SafeLoader reading `1e6` as a float, with aliases, keys and integers bounded."""

        limit_error = LimitError

        def __init__(self, stream: Any) -> None:
            super().__init__(stream)
            self._sizes: dict[yaml.Node, int] = {}  # values under a node, aliases expanded
            self._aliases = 0
            self._expanded = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            node: Any
            if not self.check_event(yaml.AliasEvent):
                node = super().compose_node(parent, index)
                children: list[Any] = []
                if isinstance(node, yaml.SequenceNode):
                    children = node.value
                elif isinstance(node, yaml.MappingNode):
                    children = [n for pair in node.value for n in pair]
                self._sizes[node] = 1 + sum(self._sizes[c] for c in children)
                return node
            event = self.peek_event()
            node = super().compose_node(parent, index)  # an undefined alias is refused here
            mark, name = event.start_mark, f"*{event.anchor}"
            size = self._sizes.get(node)
            if size is None:  # its anchor's node is still being composed
                raise LimitError(None, None, f"recursive alias {name} (holds itself)", mark)
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise LimitError(None, None, f"more than {MAX_ALIASES} aliases (at {name})", mark)
            self._expanded += size
            if self._expanded > MAX_ALIAS_NODES:
                raise LimitError(
                    None, None,
                    f"aliases expand to more than {MAX_ALIAS_NODES:,} values (at {name})",
                    mark,
                )  # fmt: skip
            return node

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            if isinstance(node, yaml.MappingNode):
                first: dict[Any, Any] = {}
                for key_node, _ in node.value:
                    if key_node.tag in ("tag:yaml.org,2002:merge", "tag:yaml.org,2002:value"):
                        continue  # `<<: *base` then a key of base: an override, not a duplicate
                    key = self.construct_object(key_node, deep=False)
                    try:
                        seen = first.setdefault(key, key_node)
                    except TypeError:  # unhashable: SafeConstructor refuses it below
                        continue
                    if seen is not key_node:
                        raise LimitError(
                            None, None, f"duplicate key {short_repr(key)}", key_node.start_mark,
                            f"(first at line {seen.start_mark.line + 1})",
                        )  # fmt: skip
            return super().construct_mapping(node, deep=deep)

        def construct_yaml_int(self, node: Any) -> Any:
            try:
                return super().construct_yaml_int(node)
            except ValueError:  # more digits than Python converts (sys.get_int_max_str_digits)
                digits = sum(c.isdigit() for c in str(node.value))
                raise LimitError(
                    None, None, f"an integer of {digits} digits", node.start_mark
                ) from None

    SettingsLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float", _FLOAT_EXP, list("-+.0123456789")
    )
    SettingsLoader.add_constructor("tag:yaml.org,2002:int", SettingsLoader.construct_yaml_int)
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
    what is not YAML, not a mapping, or past a limit (`MAX_SETTINGS_BYTES` of text, the
    aliases, a duplicate key: see `settings_loader`), naming the line where YAML has one."""
    import yaml

    if len(text) > MAX_SETTINGS_BYTES:
        raise ConfigError(
            f"{where}: the settings are larger than {format_bytes(MAX_SETTINGS_BYTES)}"
        )
    if "\x00" in text:
        raise ConfigError(f"{where}: the text holds NUL characters (not a YAML file)")
    loader: Any = settings_loader()
    try:
        data = yaml.load(text, Loader=loader)  # a SafeLoader subclass
    except loader.limit_error as exc:
        mark = exc.problem_mark
        note = f" {exc.note}" if exc.note else ""
        raise ConfigError(
            f"{where}: {exc.problem} at line {mark.line + 1}, column {mark.column + 1}{note}"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        text_ = problem if problem else " ".join(str(exc).split())
        raise ConfigError(_cut(f"{where}: not YAML{at}: {text_}")) from None
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested too deeply") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of settings, got {type(data).__name__}")
    return data


def load_settings_file(path: str | Path, option: str = "--config") -> dict[str, Any]:
    """The settings mapping of a YAML file (see `parse_settings`), named `option PATH` in
    its errors (ConfigError, one line): unreadable, larger than `MAX_SETTINGS_BYTES` (at most
    that many bytes plus one are read: `/dev/zero` or an endless FIFO ends at once), not
    UTF-8, not YAML, past a limit, not a mapping."""
    p = Path(path)
    where = f"{option} {p}"
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_SETTINGS_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > MAX_SETTINGS_BYTES:
        raise ConfigError(
            f"{where}: the file is larger than {format_bytes(MAX_SETTINGS_BYTES)} "
            f"(a settings file may hold at most {MAX_SETTINGS_BYTES:,} bytes)"
        )
    return parse_settings(_decode(raw, where), where)
