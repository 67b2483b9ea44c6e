"""`arte experiment ...`: the paper's studies, on the sweep engine (resumable, Ray)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from arte.cli import (
    experiment_adaptation,
    experiment_constraint,
    experiment_search,
    experiment_terrain,
    values,
)
from arte.cli.paths import writable_dir

app = typer.Typer(help="The paper's studies", no_args_is_help=True)
console = Console()
experiment_terrain.register(app)
experiment_constraint.register(app)
experiment_adaptation.register(app)
experiment_search.register(app)


def _refuse(message: str) -> typer.Exit:
    """Print `message` as one line on stderr; the exit (status 2) to raise."""
    Console(stderr=True).print(f"[red]error:[/red] {escape(message)}", highlight=False,
                               soft_wrap=True)  # fmt: skip
    return typer.Exit(2)


def trial_seeds(trials: int | None, seeds: str | None, allow_reserved: bool) -> list[int]:
    """The trials' seeds of `arte experiment table2`: `--seeds` (comma separated, each once)
    or `--trials N` (0..N-1; 5 when neither is given), never both; a seed of
    `RESERVED_SEEDS` only with `allow_reserved`. InputError (one line) otherwise."""
    from arte.core.errors import InputError
    from arte.experiments.table2.spec import RESERVED_SEEDS

    if trials is not None and seeds is not None:
        raise InputError("--trials and --seeds exclude each other: give the count or the seeds")
    if seeds is None:
        chosen = list(range(5 if trials is None else trials))
        where = f"--trials {len(chosen)}"
    else:
        items = [v.strip() for v in seeds.split(",") if v.strip()]
        if not items:
            raise InputError(f"--seeds {seeds!r}: no seed given (comma separated integers)")
        chosen = []
        for item in items:
            if not item.isdigit():
                raise InputError(f"--seeds: {item!r} is not a seed (an integer >= 0)")
            if int(item) in chosen:
                raise InputError(f"--seeds: seed {int(item)} is given twice")
            chosen.append(int(item))
        where = f"--seeds {','.join(map(str, chosen))}"
    reserved = [t for t in chosen if t in RESERVED_SEEDS]
    if reserved and not allow_reserved:
        lo, hi = RESERVED_SEEDS[0], RESERVED_SEEDS[-1]
        raise InputError(
            f"{where} includes seed {', '.join(map(str, reserved))}: seeds {lo}–{hi} are kept "
            "for an independent check (--allow-reserved-seeds overrides)"
        )
    return chosen


@app.command("table2")
def table2(
    trials: int | None = typer.Option(
        None, min=1, help="Trials 0..trials-1, the seed of each run (default 5); or --seeds."
    ),
    seeds: str | None = typer.Option(
        None,
        help="The trials' seeds, comma separated (e.g. 10,11,12,13,14; a trial's held-out world "
        "is seed + 1); instead of --trials.",
    ),
    allow_reserved_seeds: bool = typer.Option(
        False, "--allow-reserved-seeds", help="Allow seeds 5-9 (kept for an independent check)."
    ),
    envs: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    methods: str = typer.Option(
        "mean,off,ft,er,mir,eru,oracle",
        help="Methods, comma separated (oracle: the true felt cost's costmap, the bound; "
        "offline-oracle: the offline condition's true felt cost, what no learning online gets).",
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
    prior: str = typer.Option(
        "none",
        help="What the drive starts with besides its own scans: none, or tour (the map of the "
        "online tour the run learned from, priced by its model as it learns; docs/table2.md).",
    ),
) -> None:
    """Table II: PMI of start-to-goal navigation per env and method, mean (std) over trials,
    with success, time, path length, the costmap against the probe, held-out accuracy,
    paired differences ARTE − each baseline, and Fig. 5. Resumable: finished runs are kept.

    The study is `arte.experiments.table2` on the sweep engine (docs/table2.md)."""
    from arte.core.errors import ArteError
    from arte.experiments.table2 import Table2Study, prepare_cache, study_specs
    from arte.sweep import SweepError, run_study

    try:  # every refusal before anything is written: one line, exit status 2
        chosen = trial_seeds(trials, seeds, allow_reserved_seeds)
        specs = study_specs(
            chosen,
            values.names(envs, "--envs"),
            values.names(methods, "--methods"),
            max_time_s=max_time,
            cache_dir=str(cache),
            prior=None if prior == "none" else prior,
        )
        writable_dir(out)
        writable_dir(cache, "--cache")
    except ArteError as exc:
        raise _refuse(str(exc)) from exc
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if ray_address is None:  # collect missing sample sets once, before parallel runs need them
        with console.status("checking the sample cache (a missing set takes minutes)"):
            prepare_cache(specs, workers)
    try:
        results = run_study(Table2Study(out, tuple(specs), cmd), specs, workers, ray_address)
    except SweepError as exc:
        console.print(f"[red]{exc}[/red]", highlight=False)
        console.print(f"report (failed runs listed): {out / 'table2.md'}")
        raise typer.Exit(1) from exc
    console.print(f"{len(results)}/{len(specs)} runs finished; table: {out / 'table2.md'}")
