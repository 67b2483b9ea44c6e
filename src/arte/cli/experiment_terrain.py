"""`arte experiment terrain-ocl`: FT, ER, MIR, ERU on the self-supervised terrain stream.

`register(app)` adds the command to a typer app (the `experiment` group calls it); the study
itself is `arte.experiments.terrain_ocl` on the sweep engine.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console

from arte.cli.paths import writable_dir
from arte.cli.values import finite, names, refuse
from arte.core.errors import ArteError
from arte.learning.config import ERU_LAMBDA, ERU_TAU

console = Console()


def terrain_ocl(
    seeds: int = typer.Option(5, min=1, help="Seeds 0..seeds-1 (data: cache seed s % 3)."),
    methods: str = typer.Option("ft,er,mir,eru", help="Comma-separated: ft, er, mir, eru."),
    out: Path = typer.Option(
        Path("results/terrain_ocl"), help="Output folder: runs/<key>.json, the report."
    ),
    workers: int = typer.Option(1, min=1, help="Ray CPUs (local cluster); 1: in-process."),
    ray_address: str | None = typer.Option(None, help="Join this Ray cluster instead."),
    cache: Path = typer.Option(Path("runs/cache"), help="Folder of the cached sample sets."),
    inits: str = typer.Option("off,random", help="Starting models: off, random."),
    references: bool = typer.Option(
        True, "--references/--no-references", help="Also run the joint and gbdt references."
    ),
    eru_lambda: float = typer.Option(
        ERU_LAMBDA, min=0.0, help="ERU λ (learning.config.ERU_LAMBDA, as the loop)."
    ),
    eru_tau: float = typer.Option(ERU_TAU, min=1e-6, help="ERU τ (learning.config.ERU_TAU)."),
    lr: float | None = typer.Option(
        None,
        min=1e-6,
        help="SGD lr of the online learners (default: learning.config.SURVEY_LR, Mai et al.'s 0.1).",
    ),
) -> None:
    """ERU on its own ground: the six terrain tasks (env1-3 × offline/online) as a Table III
    stream; accuracy, forgetting, paired differences by seed. Resumable."""
    from arte.experiments.terrain_ocl import TerrainStudy, terrain_specs
    from arte.experiments.terrain_ocl.spec import INITS, METHODS
    from arte.learning.config import SURVEY_LR
    from arte.sweep import run_study

    try:  # every argument checked before anything is written (issue 31)
        specs = terrain_specs(
            names(methods, "--methods", METHODS),
            seeds,
            names(inits, "--inits", INITS),
            references=references,
            eru_lambda=finite(eru_lambda, "--eru-lambda"),
            eru_tau=finite(eru_tau, "--eru-tau"),
            lr=SURVEY_LR if lr is None else finite(lr, "--lr"),
            cache=str(cache),
        )
        writable_dir(out)
    except ArteError as exc:
        raise refuse(str(exc)) from exc
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    results = run_study(TerrainStudy(out, cmd), specs, workers, ray_address)
    console.print(f"{len(results)}/{len(specs)} runs finished; report: {out / 'terrain_ocl.md'}")


def register(app: typer.Typer) -> None:
    """Add `terrain-ocl` to `app`."""
    app.command("terrain-ocl")(terrain_ocl)


__all__ = ["register", "terrain_ocl"]
