"""`arte experiment adaptation`: does online learning re-rank the places after the change?

`register(app)` adds the command to a typer app (the `experiment` group calls it); the study
itself is `arte.experiments.adaptation` on the sweep engine.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from arte.cli.paths import writable_dir
from arte.cli.values import finite, ints, names, numbers, refuse
from arte.core.errors import ArteError
from arte.core.limits import MAX_SEED

console = Console()


def adaptation(
    envs: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    seeds: str = typer.Option("0,1,2", help="Data seeds s (each scored on seed s + 1)."),
    methods: str = typer.Option(
        "ft,er,mir,eru,reference", help="Comma separated: ft, er, mir, eru, reference."
    ),
    counts: str = typer.Option("0,50,100,200,500", help="Online samples after which to score."),
    iterations: int = typer.Option(1, min=1, max=1000, help="Optimiser steps per batch."),
    lr: float | None = typer.Option(None, min=1e-6, help="Online SGD rate (default: the loop's)."),
    memory_batch: int | None = typer.Option(None, min=1, help="Replayed examples per step."),
    label_sigma: float | None = typer.Option(
        None, min=0.0, help="Online loss's ordinal spread in classes (0: cross-entropy)."
    ),
    optimizer: str | None = typer.Option(None, help="sgd or adam (default: the loop's)."),
    replay_steps: int | None = typer.Option(
        None, min=0, max=10_000, help="Memory steps after each batch (default: the loop's)."
    ),
    replay_batch: int | None = typer.Option(
        None, min=1, max=100_000, help="Examples of each memory step (default: the loop's)."
    ),
    eru_lambda: str | None = typer.Option(
        None, help="ERU λ, comma separated for a grid (default: the loop's)."
    ),
    eru_tau: str | None = typer.Option(
        None, help="ERU τ, comma separated for a grid (default: the loop's)."
    ),
    views: bool = typer.Option(True, "--views/--no-views", help="Learn the far views too."),
    samples: int = typer.Option(500, min=50, help="Samples of each cached tour."),
    out: Path = typer.Option(Path("results/adaptation"), help="Folder: runs/, the report."),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the sample sets."),
    workers: int = typer.Option(1, min=1, help="Ray CPUs (local cluster); 1: in-process."),
) -> None:
    """Adaptation and forgetting against online samples learned: each learner from the Off
    model, scored held out on the next seed's online and offline tours, with the gradient-
    boosted reference on the same samples. Resumable: a rerun skips the finished runs, and a
    run of other settings (other --counts, --lr, ...) is stored beside the older ones."""
    from arte.experiments.adaptation import METHODS, AdaptationStudy, adaptation_specs
    from arte.sweep import SweepError, run_study

    try:  # every argument checked before anything is written or collected (issue 31)
        lams = [None] if eru_lambda is None else numbers(eru_lambda, "--eru-lambda")
        taus = [None] if eru_tau is None else numbers(eru_tau, "--eru-tau")
        finite(lr, "--lr")
        finite(label_sigma, "--label-sigma")
        env_list = names(envs, "--envs")
        seed_list = ints(seeds, "--seeds", 0, MAX_SEED - 1)
        method_list = names(methods, "--methods", METHODS)
        count_list = tuple(ints(counts, "--counts", 0, 10**9))
        specs = []
        for lam in lams:
            for tau in taus:
                for spec in adaptation_specs(
                    env_list, seed_list, method_list,
                    counts=count_list, iterations=iterations, lr=lr,
                    memory_batch=memory_batch, label_sigma=label_sigma, optimizer=optimizer,
                    replay_steps=replay_steps, replay_batch=replay_batch, views=views,
                    samples=samples, cache=str(cache),
                    **({} if lam is None else {"eru_lambda": lam}),
                    **({} if tau is None else {"eru_tau": tau}),
                ):  # fmt: skip
                    if spec not in specs:  # the other methods ignore λ, τ: run them once
                        specs.append(spec)
        writable_dir(out)
        writable_dir(cache, "--cache")
    except ArteError as exc:
        raise refuse(str(exc)) from exc
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        results = run_study(AdaptationStudy(out, cmd), specs, workers)
    except SweepError as exc:
        console.print(f"[red]{escape(str(exc))}[/red]", highlight=False)
        console.print(f"report (failed runs listed): {out / 'adaptation.md'}")
        raise typer.Exit(1) from exc
    except ArteError as exc:
        raise refuse(str(exc)) from exc
    console.print(f"{len(results)}/{len(specs)} runs finished; report: {out / 'adaptation.md'}")


def register(app: typer.Typer) -> None:
    """Add `adaptation` to `app`."""
    app.command("adaptation")(adaptation)


__all__ = ["adaptation", "register"]
