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
from rich.markup import escape

from arte.cli.paths import writable_dir
from arte.cli.values import ints, names, refuse
from arte.core.errors import ArteError

console = Console()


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
    drives through ARTE's own loop (docs/constraint_map.md). Prints one line a run. Resumable:
    each run is stored as it finishes (runs/<key>.json) and a rerun reuses the finished runs."""
    from arte.experiments.constraint_map import (
        ConstraintStudy,
        stored_runs,
        study_specs,
        summarise,
    )
    from arte.mapping.config import GridMapConfig
    from arte.sweep import SweepError, run_study

    try:  # every argument checked before anything runs or is written (issue 31)
        env_list = names(envs, "--envs")
        seed_list = ints(seeds, "--seeds")
        route_list = names(routes, "--routes")
        map_config = GridMapConfig(constraint=rule)
        specs = study_specs(env_list, seed_list, route_list, map_config)
        writable_dir(out)
    except ArteError as exc:
        raise refuse(str(exc)) from exc
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        done = run_study(ConstraintStudy(out, cmd, console.print), specs, progress=False)
    except SweepError as exc:
        console.print(f"[red]{escape(str(exc))}[/red]", highlight=False)
        console.print(f"report (failed runs listed): {out / 'constraint_map.md'}")
        raise typer.Exit(1) from exc
    for name, s in summarise(stored_runs(done, specs)).items():
        console.print(
            f"{name}: precision {s['precision']:.3f} (tall {s['precision_tall']:.3f}), recall "
            f"{s['obstacles_detected']}/{s['obstacles_near_path']} = {s['recall']:.3f}"
        )
    console.print(f"report: {out / 'constraint_map.md'}")


def register(app: typer.Typer) -> None:
    """Add `constraint-map` to `app`."""
    app.command("constraint-map")(constraint_map)


__all__ = ["constraint_map", "register"]
