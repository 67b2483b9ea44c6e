"""`arte experiment constraint-map`: the constraint map against the simulator's truth.

`register(app)` adds the command to a typer app (the `experiment` group calls it); the study
itself is `arte.experiments.constraint_map` (docs/constraint_map.md).
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console

from arte.cli.paths import writable_dir

console = Console()


def _csv(text: str, name: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise typer.BadParameter(f"{name} needs at least one value")
    return items


def constraint_map(
    envs: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    seeds: str = typer.Option("0,1,2", help="Seeds, comma separated."),
    routes: str = typer.Option("direct", help="Routes driven, comma separated."),
    rule: str = typer.Option("evidence", help="GridMapConfig.constraint: evidence or height."),
    out: Path = typer.Option(
        Path("results/constraint_map"), help="Folder: constraint_map.md and .json."
    ),
) -> None:
    """Precision and recall of the lethal cells against the simulator's rocks, on scripted
    drives through ARTE's own loop (docs/constraint_map.md). Prints one line a run."""
    from arte.experiments.constraint_map import run_study
    from arte.mapping.config import GridMapConfig

    writable_dir(out)
    seed_list = [int(s) for s in _csv(seeds, "--seeds")]
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    _, summary = run_study(
        _csv(envs, "--envs"),
        seed_list,
        out,
        routes=_csv(routes, "--routes"),
        map_config=GridMapConfig(constraint=rule),
        cmd=cmd,
        progress=console.print,
    )
    for name, s in summary.items():
        console.print(
            f"{name}: precision {s['precision']:.3f} (tall {s['precision_tall']:.3f}), recall "
            f"{s['obstacles_detected']}/{s['obstacles_near_path']} = {s['recall']:.3f}"
        )
    console.print(f"report: {out / 'constraint_map.md'}")


def register(app: typer.Typer) -> None:
    """Add `constraint-map` to `app`."""
    app.command("constraint-map")(constraint_map)


__all__ = ["constraint_map", "register"]
