"""Markdown tables of every parameter of every registered environment (docs/sim.md embeds the
output; a test keeps the two equal)."""

from __future__ import annotations

import dataclasses

from arte.sim.envs import ENVIRONMENTS
from arte.sim.terrain import GroundType, TerrainParams, VegetationType


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


def _changed(off: object, on: object) -> str:
    a, b = _fmt(off), _fmt(on)
    return a if a == b else f"**{a} → {b}**"


def _rows(name: str, off: tuple, on: tuple, fields: list[str]) -> list[str]:
    lines = [f"| {name} | " + " | ".join(fields) + " |", "|---" * (len(fields) + 1) + "|"]
    by_name = {x.name: x for x in on}
    for x in off:
        y = by_name.get(x.name, x)
        cells = [_changed(getattr(x, f), getattr(y, f)) for f in fields]
        lines.append(f"| {x.name} | " + " | ".join(cells) + " |")
    return lines


def environment_table(env: str) -> str:
    """Markdown: terrain globals, ground types, vegetation types, patches and rock fields of
    `env`; a value that changes from offline to online is shown bold as `offline → online`."""
    d = ENVIRONMENTS[env]
    off, on = d.terrain_params("offline"), d.terrain_params("online")
    out = [f"### {env}: {d.description}", ""]
    out.append(
        f"Start {_fmt(d.start[:2])} heading {_fmt(d.start[2])} rad, goal {_fmt(d.goal)}; routes: "
    )
    out[-1] += "; ".join(f"{n} {_fmt(r)}" for n, r in d.routes)
    out.append("")
    scalar = [
        f.name
        for f in dataclasses.fields(TerrainParams)
        if f.name not in ("grounds", "vegetations", "patches", "rocks", "rock_fields", "keep_clear")
    ]
    out += ["| terrain | value |", "|---|---|"]
    out += [f"| {n} | {_changed(getattr(off, n), getattr(on, n))} |" for n in scalar]
    out.append("")
    # every field of the types but the name: a parameter added later is documented with it
    gfields = [f.name for f in dataclasses.fields(GroundType) if f.name != "name"]
    out += [*_rows("ground type", off.grounds, on.grounds, gfields), ""]
    if off.vegetations:
        vfields = [f.name for f in dataclasses.fields(VegetationType) if f.name != "name"]
        out += [*_rows("vegetation", off.vegetations, on.vegetations, vfields), ""]
    out += ["| # | patch region (x0, y0, x1, y1) | ground | vegetation | coverage | blob radius |"]
    out += ["|---|---|---|---|---|---|"]
    for i, (p, q) in enumerate(zip(off.patches, on.patches, strict=True)):
        veg = "(clear)" if p.vegetation == "" else _fmt(p.vegetation or "-")
        out.append(
            f"| {i} | {_fmt(p.region)} | {p.ground or '-'} | {veg} | "
            f"{_changed(p.coverage, q.coverage)} | {_fmt(p.blob_radius_m)} |"
        )
    out.append("")
    out += [
        "| rock field region | count | radius range | height range | on trails |",
        "|---|---|---|---|---|",
    ]
    for rf in off.rock_fields:
        out.append(
            f"| {_fmt(rf.region)} | {rf.count} | {_fmt(rf.radius_m)} | {_fmt(rf.height_m)} | "
            f"{'yes' if rf.on_trails else 'no'} |"
        )
    out.append("")
    return "\n".join(out)


def all_tables() -> str:
    """The tables of every registered environment, in name order."""
    return "\n".join(environment_table(e) for e in sorted(ENVIRONMENTS))


def config_table() -> str:
    """Markdown: the defaults of the robot, sensor and episode configuration."""
    from arte.sim.config import ImuConfig, LidarConfig, OdomConfig, SimConfig, SimRobot

    out = ["| component | field | default |", "|---|---|---|"]
    for cls in (SimRobot, LidarConfig, ImuConfig, OdomConfig, SimConfig):
        inst = cls()
        for f in dataclasses.fields(cls):
            value = getattr(inst, f.name)
            if dataclasses.is_dataclass(value):
                continue
            out.append(f"| {cls.__name__} | {f.name} | {_fmt(value)} |")
    return "\n".join(out) + "\n"
