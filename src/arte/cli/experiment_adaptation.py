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

from arte.cli.paths import writable_dir
from arte.core.errors import ArteError

console = Console()


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _num(text: str, name: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise typer.BadParameter(f"{name} must be numbers, comma separated: {text!r}") from exc
    if not (v == v and abs(v) != float("inf")) or v < 0:
        raise typer.BadParameter(f"{name} must be finite numbers >= 0, got {text!r}")
    return v


def _ints(text: str, name: str) -> list[int]:
    try:
        return [int(t) for t in _csv(text)]
    except ValueError as exc:
        raise typer.BadParameter(f"{name} must be integers, comma separated: {text!r}") from exc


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
    boosted reference on the same samples. Resumable."""
    from arte.experiments.adaptation import adaptation_specs, run_study

    try:
        writable_dir(out)
        writable_dir(cache, "--cache")
        lams = [None] if eru_lambda is None else [_num(v, "--eru-lambda") for v in _csv(eru_lambda)]
        taus = [None] if eru_tau is None else [_num(v, "--eru-tau") for v in _csv(eru_tau)]
        if not lams or not taus:
            raise typer.BadParameter("--eru-lambda and --eru-tau need at least one value")
        specs = []
        for lam in lams:
            for tau in taus:
                for spec in adaptation_specs(
                    _csv(envs), _ints(seeds, "--seeds"), _csv(methods),
                    counts=tuple(_ints(counts, "--counts")), iterations=iterations, lr=lr,
                    memory_batch=memory_batch, label_sigma=label_sigma, optimizer=optimizer,
                    replay_steps=replay_steps, replay_batch=replay_batch, views=views,
                    samples=samples, cache=str(cache),
                    **({} if lam is None else {"eru_lambda": lam}),
                    **({} if tau is None else {"eru_tau": tau}),
                ):  # fmt: skip
                    if spec not in specs:  # the other methods ignore λ, τ: run them once
                        specs.append(spec)
        cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        results = run_study(specs, out, workers, cmd)
    except ArteError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from exc
    console.print(f"{len(results)}/{len(specs)} runs finished; report: {out / 'adaptation.md'}")


def register(app: typer.Typer) -> None:
    """Add `adaptation` to `app`."""
    app.command("adaptation")(adaptation)


__all__ = ["adaptation", "register"]
