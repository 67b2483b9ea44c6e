"""`arte experiment eru-search`: ERU's λ and τ chosen on selection seeds, confirmed on others.

`register(app)` adds the command to a typer app (the `experiment` group calls it); the study
itself is `arte.experiments.eru_search` on the sweep engine. Every argument is checked before
anything is written or run: a bad one is one line on stderr and exit status 2.
"""

from __future__ import annotations

import dataclasses
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from arte.cli.paths import writable_dir
from arte.core.errors import ArteError, ConfigError

if TYPE_CHECKING:
    from arte.experiments.eru_search import Table3, Terrain


def _say(msg: str) -> None:
    typer.echo(msg)
    sys.stdout.flush()


def _fail(msg: str) -> typer.Exit:
    typer.echo("error: " + " ".join(msg.split()), err=True)
    return typer.Exit(2)


def _one_int(text: str | None, name: str, lo: int, hi: int) -> int | None:
    from arte.experiments.eru_search.plan import parse_ints

    if text is None:
        return None
    values = parse_ints(text, name, lo, hi)
    if len(values) != 1:
        raise ConfigError(f"{name}: expected one integer, got {text!r}")
    return values[0]


def _one_float(text: str | None, name: str) -> float | None:
    from arte.experiments.eru_search.plan import parse_floats

    if text is None:
        return None
    values = parse_floats(text, name)
    if len(values) != 1 or values[0] <= 0:
        raise ConfigError(f"{name}: expected one positive number, got {text!r}")
    return values[0]


def _benchmark(
    name: str,
    memory: str | None,
    confirm_memory: str | None,
    lr: float | None,
    inits: str | None,
    cache: Path | None,
    quick: dict[str, int | None],
    device: str,
    corruptions: str | None = None,
) -> Table3 | Terrain:
    """The benchmark object of `name` from the options (ConfigError for one that does not
    apply to it)."""
    from arte.experiments.eru_search.benchmarks import CORRUPTIONS, INITS, Table3, Terrain
    from arte.experiments.eru_search.plan import parse_ints, parse_words

    def mems(text: str | None, name: str) -> tuple[int, ...] | None:
        return None if text is None else parse_ints(text, name, 1, 10_000_000)

    if name == "table3":
        for opt, value in (("--inits", inits), ("--cache", cache)):
            if value is not None:
                raise ConfigError(f"{opt} is an option of the terrain benchmark, not table3")
        t3 = Table3(
            lr=lr, device=device, max_tasks=quick["max_tasks"], nf=quick["nf"] or 20,
            train_per_task=quick["train_per_task"], test_per_task=quick["test_per_task"],
        )  # fmt: skip
        if corruptions is not None:
            t3 = dataclasses.replace(
                t3, corruptions=parse_words(corruptions, "--corruptions", CORRUPTIONS)
            )
        if (sel := mems(memory, "--memory")) is not None:
            t3 = dataclasses.replace(t3, selection_memory=sel)
        if (conf := mems(confirm_memory, "--confirm-memory")) is not None:
            t3 = dataclasses.replace(t3, confirm_memory=conf)
        return t3
    if corruptions is not None:
        raise ConfigError("--corruptions is an option of table3, not terrain")
    for opt, v in quick.items():
        if v is not None:
            raise ConfigError(f"--{opt.replace('_', '-')} is an option of table3, not terrain")
    if confirm_memory is not None:
        raise ConfigError("--confirm-memory is an option of table3 (terrain: --memory)")
    if device != "cpu":
        raise ConfigError("--device is an option of table3 (the terrain runs are on the CPU)")
    terrain = Terrain(
        inits=parse_words(inits, "--inits", INITS) if inits is not None else INITS,
        lr=lr,
        cache=str(cache if cache is not None else Path("runs/cache")),
    )
    if (mem := mems(memory, "--memory")) is not None:
        terrain = dataclasses.replace(terrain, memory=mem)
    return terrain


def eru_search(
    benchmark: str = typer.Option("table3", help="table3 (MNIST-5k) or terrain."),
    out: Path | None = typer.Option(
        None, help="Folder: runs/<key>.json, eru_search.md/.json/.png [results/eru_search_<b>]."
    ),
    lambdas: str = typer.Option("1e-4,1e-3,1e-2,1e-1", help="ERU λ grid, comma separated."),
    taus: str = typer.Option("0.5,2,8", help="ERU τ grid, comma separated."),
    selection_seeds: str = typer.Option("0,1", help="Seeds the setting is chosen on."),
    confirm_seeds: str = typer.Option("10,11,12,13,14", help="Seeds it is confirmed on."),
    allow_reserved_seeds: bool = typer.Option(
        False, help="Accept seeds 5-9 (the project keeps them for an independent check)."
    ),
    memory: str | None = typer.Option(
        None, help="Memory sizes of the selection (table3: 1000) or of both phases (terrain: 500)."
    ),
    confirm_memory: str | None = typer.Option(
        None, help="table3: memory sizes of the confirmation [100,1000]."
    ),
    lr: str | None = typer.Option(
        None, help="SGD lr of every arm [table3: 0.03, IMAGE_BENCHMARK_LR; terrain: 0.1]."
    ),
    workers: str = typer.Option("1", help="Ray CPUs (local cluster); 1: in-process."),
    ray_address: str | None = typer.Option(None, help="Join this Ray cluster instead."),
    inits: str | None = typer.Option(None, help="terrain: starting models [off,random]."),
    cache: Path | None = typer.Option(None, help="terrain: the sample-set cache [runs/cache]."),
    max_tasks: str | None = typer.Option(None, help="table3 quick checks: the first tasks."),
    nf: str | None = typer.Option(None, help="table3 quick checks: Reduced ResNet18 width."),
    train_per_task: str | None = typer.Option(None, help="table3 quick checks: images/task."),
    test_per_task: str | None = typer.Option(None, help="table3 quick checks: test images/task."),
    device: str = typer.Option("cpu", help="table3: torch device of each run."),
    corruptions: str | None = typer.Option(
        None, help="table3: the corruptions searched, comma separated [noise,blur,occlusion]."
    ),
) -> None:
    """ERU's λ and τ searched honestly: a grid with ER and MIR on selection seeds, then the
    selected setting, ER and MIR on confirmation seeds, paired differences and a verdict.
    Resumable (finished runs are skipped); the report is rewritten after every run."""
    from arte.experiments.eru_search import SearchPlan
    from arte.experiments.eru_search.plan import parse_floats, parse_ints

    try:
        plan = SearchPlan(
            benchmark,
            lambdas=parse_floats(lambdas, "--lambdas"),
            taus=parse_floats(taus, "--taus"),
            selection_seeds=parse_ints(selection_seeds, "--selection-seeds"),
            confirm_seeds=parse_ints(confirm_seeds, "--confirm-seeds"),
            allow_reserved_seeds=allow_reserved_seeds,
        )
        n_workers = _one_int(workers, "--workers", 1, 4096)
        quick = {
            "max_tasks": _one_int(max_tasks, "--max-tasks", 1, 10),
            "nf": _one_int(nf, "--nf", 1, 4096),
            "train_per_task": _one_int(train_per_task, "--train-per-task", 1, 10_000_000),
            "test_per_task": _one_int(test_per_task, "--test-per-task", 1, 10_000_000),
        }
        bench = _benchmark(
            benchmark, memory, confirm_memory, _one_float(lr, "--lr"), inits, cache, quick,
            device, corruptions,
        )  # fmt: skip
    except ArteError as exc:
        raise _fail(str(exc)) from None
    folder = out if out is not None else Path(f"results/eru_search_{benchmark}")
    n1 = len(plan.selection_arms()) * len(plan.selection_seeds) * len(bench.selection_cells())
    _say(
        f"eru-search on {benchmark}: phase 1 has {n1} runs ({len(plan.settings)} ERU settings, "
        f"ER and MIR × {len(bench.selection_cells())} cells × {len(plan.selection_seeds)} "
        f"seeds); building the runs (the first import of torch takes a few seconds)"
    )
    from arte.experiments.eru_search import run_search
    from arte.sweep import SweepError

    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        from arte.experiments.eru_search.selection import phase1_runs

        phase1_runs(plan, bench)  # its specs check every field, before anything is written
        writable_dir(folder)
        state = run_search(plan, bench, folder, n_workers or 1, ray_address, cmd, say=_say)
    except SweepError as exc:
        typer.echo(str(exc), err=True)
        _say(f"report (failed runs listed): {folder / 'eru_search.md'}")
        raise typer.Exit(1) from exc
    except ArteError as exc:
        raise _fail(str(exc)) from None
    done = sum(k in state.results for k in state.keys)
    _say(f"{done}/{len(state.keys)} runs finished; report: {folder / 'eru_search.md'}")


def register(app: typer.Typer) -> None:
    """Add `eru-search` to `app`."""
    app.command("eru-search")(eru_search)


__all__ = ["eru_search", "register"]
