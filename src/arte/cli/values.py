"""The comma-separated options of the `arte` commands (--envs, --seeds, --methods, --memory,
...), parsed in one place before anything runs or is written (issue 31): an empty list, a
repeated item, an integer that is not one (`1e20`) or out of range, a number that is not
finite is a ConfigError naming the option, which `arte.cli.main.cli` (or the command, through
`refuse`) prints as one line on stderr with exit status 2."""

from __future__ import annotations

import math

import typer
from rich.console import Console
from rich.markup import escape

from arte.core.errors import ConfigError
from arte.core.limits import MAX_SEED


def items(text: str, option: str) -> list[str]:
    """The comma-separated items of `text`, each once; ConfigError for none or a repeat."""
    out = [t.strip() for t in text.split(",") if t.strip()]
    if not out:
        raise ConfigError(f"{option} {text!r}: needs at least one value (comma separated)")
    for t in out:
        if out.count(t) > 1:
            raise ConfigError(f"{option}: {t!r} is given twice")
    return out


def names(text: str, option: str, known: tuple[str, ...] | None = None) -> list[str]:
    """`items`, each one of `known` when given."""
    out = items(text, option)
    bad = [t for t in out if known is not None and t not in known]
    if bad:
        raise ConfigError(
            f"{option}: unknown {', '.join(map(repr, bad))}; known: {', '.join(known or ())}"
        )
    return out


def ints(text: str, option: str, lo: int = 0, hi: int = MAX_SEED) -> list[int]:
    """`items` as integers in [lo, hi] (digits only: `1e20` and `1.0` are not integers)."""
    out = []
    for t in items(text, option):
        digits = t[1:] if t.startswith("-") else t
        if not digits.isdigit() or not digits.isascii():
            raise ConfigError(f"{option}: {t!r} is not an integer")
        v = int(t)
        if not lo <= v <= hi:
            raise ConfigError(f"{option}: {v} must lie in [{lo}, {hi}]")
        out.append(v)
    return out


def numbers(text: str, option: str, lo: float = 0.0) -> list[float]:
    """`items` as finite numbers >= lo."""
    out = []
    for t in items(text, option):
        try:
            v = float(t)
        except ValueError:
            raise ConfigError(f"{option}: {t!r} is not a number") from None
        if not math.isfinite(v) or v < lo:
            raise ConfigError(f"{option}: {t!r} must be a finite number >= {lo:g}")
        out.append(v)
    return out


def seeds(text: str, option: str = "--seeds") -> list[int]:
    """Seeds: `ints` within numpy's seed range [0, MAX_SEED], each once."""
    return ints(text, option, 0, MAX_SEED)


def finite(value: float | None, option: str) -> float | None:
    """`value` unless it is NaN or infinite (typer's bounds let both through)."""
    if value is not None and not math.isfinite(value):
        raise ConfigError(f"{option} {value}: must be a finite number")
    return value


def refuse(message: str) -> typer.Exit:
    """Print `message` as one line on stderr; the exit (status 2) to raise."""
    text = " ".join(message.split())
    Console(stderr=True).print(f"[red]error:[/red] {escape(text)}", highlight=False, soft_wrap=True)
    return typer.Exit(2)


__all__ = ["finite", "ints", "items", "names", "numbers", "refuse"]
