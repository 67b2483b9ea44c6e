"""The comma-separated options of the `arte` commands (--envs, --seeds, --methods, --memory,
...), parsed in one place: each is a non-empty list, every item checked, and a bad one is a
`typer.BadParameter` naming the option, which `arte.cli.main.cli` prints as one line with exit
status 2 before any work starts."""

from __future__ import annotations

import typer

from arte.core.limits import MAX_SEED


def names(text: str, option: str, choices: tuple[str, ...] | None = None) -> list[str]:
    """The items of `text` (comma separated, blanks dropped), at least one; each one of
    `choices` when given. BadParameter otherwise."""
    items = [v.strip() for v in text.split(",") if v.strip()]
    if not items:
        raise typer.BadParameter(f"{option} needs at least one value, got {text!r}")
    if choices is not None:
        bad = [v for v in items if v not in choices]
        if bad:
            raise typer.BadParameter(
                f"{option}: unknown {', '.join(map(repr, bad))}; choose from {', '.join(choices)}"
            )
    return items


def integers(text: str, option: str, lo: int = 0, hi: int = MAX_SEED) -> list[int]:
    """The integers of `text` (comma separated), at least one, each in [lo, hi]: '1e20', 'a',
    '1.5' or '-1' (with lo = 0) are BadParameter, before any work."""
    out: list[int] = []
    for item in names(text, option):
        try:
            v = int(item, 10)
        except ValueError:
            raise typer.BadParameter(f"{option}: {item!r} is not an integer") from None
        if not lo <= v <= hi:
            raise typer.BadParameter(f"{option}: {v} is outside [{lo}, {hi}]")
        out.append(v)
    return out


def seeds(text: str, option: str = "--seeds") -> list[int]:
    """Seeds: non-negative integers within numpy's seed range, at least one, each once."""
    out = integers(text, option, 0, MAX_SEED)
    twice = sorted({s for s in out if out.count(s) > 1})
    if twice:
        raise typer.BadParameter(f"{option}: seed {twice[0]} is given twice")
    return out
