"""`arte experiment ...`: the paper's studies, on the sweep engine (resumable, Ray)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console

from arte.cli import (
    experiment_adaptation,
    experiment_constraint,
    experiment_search,
    experiment_terrain,
)
from arte.cli.paths import writable_dir

app = typer.Typer(help="The paper's studies", no_args_is_help=True)
console = Console()
experiment_terrain.register(app)
experiment_constraint.register(app)
experiment_adaptation.register(app)
experiment_search.register(app)


def _csv(value: str, name: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise typer.BadParameter(f"{name} needs at least one value")
    return items


@app.command("table2")
def table2(
    trials: int = typer.Option(5, min=1, help="Trials 0..trials-1 (the seed of each run)."),
    envs: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    methods: str = typer.Option(
        "mean,off,ft,er,mir,eru,oracle",
        help="Methods, comma separated (oracle: the true felt cost's costmap, the bound).",
    ),
    out: Path = typer.Option(
        Path("results/table2"), help="Folder: runs/<key>.json, maps/, table2.md/.json, Fig. 5."
    ),
    workers: int = typer.Option(1, min=1, help="Ray CPUs of a local cluster; 1: in-process."),
    ray_address: str | None = typer.Option(
        None, help="Join this Ray cluster instead (--out and --cache must be shared storage)."
    ),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the sample sets and truth."),
    max_time: float = typer.Option(180.0, min=1.0, help="Simulated seconds before a timeout."),
) -> None:
    """Table II: PMI of start-to-goal navigation per env and method, mean (std) over trials,
    with success, time, path length, the costmap against the probe, held-out accuracy,
    paired differences ARTE − each baseline, and Fig. 5. Resumable: finished runs are kept.

    The study is `arte.experiments.table2` on the sweep engine (docs/table2.md)."""
    from arte.core.errors import ArteError
    from arte.experiments.sweep import SweepError
    from arte.experiments.table2 import prepare_cache, run_study, study_specs

    writable_dir(out)
    writable_dir(cache, "--cache")
    try:
        specs = study_specs(
            trials,
            _csv(envs, "--envs"),
            _csv(methods, "--methods"),
            max_time_s=max_time,
            cache_dir=str(cache),
        )
    except ArteError as exc:
        raise typer.BadParameter(str(exc)) from exc
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if ray_address is None:  # collect missing sample sets once, before parallel runs need them
        with console.status("checking the sample cache (a missing set takes minutes)"):
            prepare_cache(specs, workers)
    try:
        results = run_study(specs, out, workers, ray_address, cmd)
    except SweepError as exc:
        console.print(f"[red]{exc}[/red]", highlight=False)
        console.print(f"report (failed runs listed): {out / 'table2.md'}")
        raise typer.Exit(1) from exc
    console.print(f"{len(results)}/{len(specs)} runs finished; table: {out / 'table2.md'}")
