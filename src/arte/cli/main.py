"""Entry point of the `arte` command."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import typer
import typer.main
from rich.console import Console
from rich.progress import TaskID

from arte import __version__
from arte.cli import bag, bench, experiment, ros, sim, values
from arte.cli.paths import writable_dir, writable_file
from arte.cli.progress import Progress
from arte.core.limits import MAX_DURATION_S, MAX_SEED

app = typer.Typer(
    help="ARTE: adaptive robot traversability estimation (self-supervised online continual learning).",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(bag.app, name="bag")
app.add_typer(bench.app, name="bench")
app.add_typer(experiment.app, name="experiment")
app.add_typer(sim.app, name="sim")
app.add_typer(ros.app, name="ros")
console = Console()


def _version(value: bool) -> None:
    if value:
        typer.echo(f"arte {__version__}")
        raise typer.Exit()


def _stage_bars(bar: Progress) -> Callable[[str, float, float], None]:
    """progress(stage, done, total): one bar per stage, made when the stage first reports."""
    tasks: dict[str, TaskID] = {}

    def progress(stage: str, done: float, total: float) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total)
        bar.update(tasks[stage], completed=done, total=total)

    return progress


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """ARTE command line."""


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Folder the pictures and the report go to."),
    env: str = typer.Option("env1", help="Simulated environment (env1, env2, env3)."),
    samples: int = typer.Option(
        500, min=20, help="Samples of each tour: the Off model's, and ARTE's online ones."
    ),
    max_time: float = typer.Option(
        90.0, min=10.0, max=MAX_DURATION_S, help="Simulated seconds a drive may take."
    ),
    places: int = typer.Option(60, min=10, help="Places scored against the probe's truth."),
    workers: int = typer.Option(
        2, min=1, help="The tours in parallel processes, the two drives at once (Ray tasks)."
    ),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the tours and the truth."),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the world, the sensors and the learner."
    ),
    mapping_only: bool = typer.Option(
        False, "--mapping-only", help="Only build a grid map of a synthetic terrain and draw it."
    ),
    scans: int = typer.Option(12, min=1, max=200, help="Scans of the --mapping-only demo."),
) -> None:
    """Off and ARTE each drive env1 after the rain from start to goal; report whether their
    routes and PMI differ (with intervals), the costmaps against the truth, and Fig. 5."""
    writable_dir(out)
    if not mapping_only:
        writable_dir(cache, "--cache")
    if mapping_only:
        from arte.experiments.mapping_demo import run_mapping_demo

        with Progress(console=console, transient=True) as bar:
            task = bar.add_task("scanning", total=scans)
            res = run_mapping_demo(
                out, scans=scans, seed=seed, progress=lambda k, n: bar.update(task, completed=k)
            )
        console.print(
            f"{res.scans} scans, {res.points:,} points, {res.known_fraction:.0%} of the map "
            f"observed, {res.lethal_cells} lethal cells"
        )
        for p in res.images:
            console.print(f"  wrote {p}")
        return
    import sys

    from arte.core.errors import ArteError
    from arte.experiments.arte_demo import run_demo

    if places % 10:
        raise typer.BadParameter(f"--places must be a multiple of 10, got {places}")
    command = " ".join(["arte", *sys.argv[1:]]) if sys.argv[1:2] == ["demo"] else "arte demo"
    try:
        with Progress(console=console) as bar:
            res2 = run_demo(
                out, env, samples, max_time, places, seed, workers, cache_dir=cache,
                progress=_stage_bars(bar), command=command,
            )  # fmt: skip
    except ArteError as exc:
        raise typer.BadParameter(str(exc)) from exc
    from rich.markdown import Markdown

    console.print(Markdown((res2.out_dir / "report.md").read_text()))
    console.print(
        f"wrote {res2.out_dir}/ (report.md, {res2.report['figure']}, table2.md)", markup=False
    )


@app.command()
def evaluate(
    env: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    seeds: str = typer.Option("0,1,2", help="Seeds, comma separated."),
    methods: str = typer.Option("mean,off,ft,er,mir,eru", help="Methods, comma separated."),
    out: Path = typer.Option(Path("runs/evaluate"), help="Folder of the report."),
    places: int = typer.Option(60, min=10, help="Places per env and seed (a multiple of 10)."),
    offline_samples: int = typer.Option(500, min=20, help="Samples of the offline tour."),
    online_samples: int = typer.Option(500, min=10, help="Samples of the online drive."),
    workers: int = typer.Option(
        1, min=1, help="Cases at once (one env and seed each; more than 1: Ray tasks)."
    ),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the offline samples."),
) -> None:
    """Score every method's costmap after its online drive against the probe's felt cost
    (resumable: the finished cases are kept in OUT/runs/)."""
    import sys

    from arte.core.errors import ArteError
    from arte.experiments.evaluate import EvalConfig
    from arte.experiments.evaluate import evaluate as run_evaluate

    writable_dir(out)
    writable_dir(cache, "--cache")
    seed_list = tuple(values.seeds(seeds))
    try:
        cfg = EvalConfig(
            envs=tuple(values.names(env, "--env")),
            seeds=seed_list,
            methods=tuple(values.names(methods, "--methods")),
            offline_samples=offline_samples,
            online_samples=online_samples,
            places_per_env=places,
            workers=workers,
            cache_dir=str(cache),
        )
        with Progress(console=console) as bar:
            res = run_evaluate(cfg, out, _stage_bars(bar), command="arte " + " ".join(sys.argv[1:]))
    except ArteError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=2) from exc
    console.print(Path(res["paths"]["md"]).read_text())
    console.print(f"wrote {', '.join(res['paths'].values())}")


@app.command()
def offline(
    out: Path = typer.Option(..., help="File the Off model (C_r bins + weights) is written to."),
    env: str = typer.Option("env2", help="Simulated environment (env1, env2, env3)."),
    samples: int = typer.Option(500, min=20, help="Samples the scripted roam collects."),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the world, the sensors and the model."
    ),
) -> None:
    """Offline mode: roam the offline condition of an environment, collect samples, train Off."""
    from arte.pipeline import save_offline
    from arte.runners.tour import offline_model

    writable_file(out)

    with Progress(console=console) as bar:
        task = bar.add_task("offline drive", total=samples)
        model, data = offline_model(
            env, samples, seed, progress=lambda n: bar.update(task, completed=n)
        )
    save_offline(model, out)
    console.print(
        f"{len(data)} samples, C_r {np.mean([s.cost for s in data]):.3f} on average; "
        f"loss {model.losses[0]:.3f} -> {model.losses[-1]:.3f}; wrote {out}"
    )


@app.command()
def run(
    off: Path = typer.Option(..., "--offline", help="Off model file (from `arte offline`)."),
    env: str = typer.Option("env2", help="Simulated environment (env1, env2, env3)."),
    condition: str = typer.Option("online", help="Condition: offline or online."),
    method: str = typer.Option("eru", help="mean, off, ft, er, mir or eru."),
    samples: int = typer.Option(300, min=1, help="Stop after this many online samples."),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the world, the sensors and the learner."
    ),
    state: Path | None = typer.Option(None, help="Write the whole ARTE state here at the end."),
) -> None:
    """Drive an environment with ARTE learning online; print what it learned and how fast."""
    from dataclasses import replace

    from arte.pipeline import Arte, ArteConfig, configure_threads, load_offline
    from arte.pipeline import method as method_info
    from arte.runners.tour import ROAM_GOAL_RADIUS_M, drive, roam_path, robot_geometry
    from arte.sim import make_world

    if state is not None:
        writable_file(state, "--state")
    model = load_offline(off)
    world = make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    geo = robot_geometry(world)
    base = ArteConfig(method=method, seed=seed)
    cfg = replace(base, robot=geo)
    configure_threads(cfg)
    arte = Arte(cfg, model if method_info(method).needs_offline else None)
    with Progress(console=console) as bar:
        task = bar.add_task(f"{env}/{condition} {method}", total=samples)
        log = drive(
            world, arte, roam_path(world), max_samples=samples,
            progress=lambda n: bar.update(task, completed=n),
        )  # fmt: skip
    if state is not None:
        arte.save(state, include_map=True)
    p95 = arte.stage_percentiles(95.0)
    console.print(
        f"{arte.samples_seen} samples, {arte.step_count} learning steps, ended by {log.reason}; "
        f"cycle p95 {p95.get('cycle', float('nan')):.1f} ms" + (f"; wrote {state}" if state else "")
    )


@app.command()
def soak(
    env: str = typer.Option("env2", help="Simulated environment (env1, env2, env3)."),
    minutes: float = typer.Option(
        60.0, min=0.1, max=MAX_DURATION_S / 60, help="Simulated minutes to drive."
    ),
    method: str = typer.Option("eru", help="mean, off, ft, er, mir or eru."),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the world, the sensors and the learner."
    ),
    every: float = typer.Option(
        60.0, min=1.0, max=MAX_DURATION_S, help="Report every this many simulated seconds."
    ),
    warmup: float = typer.Option(
        20.0,
        "--warmup-minutes",
        "--warmup",
        min=0.0,
        max=MAX_DURATION_S / 60,
        help="Simulated minutes left out of the growth fit (the buffers fill first).",
    ),
    max_growth: float = typer.Option(
        1.0,
        "--max-growth-mib-per-h",
        min=0.0,
        max=1e6,
        help="Bound of the verdict: RSS growth after warm-up, MiB per simulated hour.",
    ),
    out: Path = typer.Option(
        Path("runs/soak"), help="Folder of soak.md, soak.json (rewritten every row), soak.png."
    ),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the offline samples."),
) -> None:
    """Drive the loop for a long time; report RSS and samples/s over time, and whether RSS
    growth after warm-up is within the bound (exit 1 when it is not)."""
    import sys

    from arte.runners.soak import SoakRow, verdict_line, write_soak
    from arte.runners.soak import soak as run_soak

    writable_dir(out)
    writable_dir(cache, "--cache")
    command = "arte " + " ".join(sys.argv[1:])
    with Progress(console=console) as bar:
        task = bar.add_task(f"soak {env} {method}", total=minutes)

        def report(row: SoakRow) -> None:
            bar.update(task, completed=row.sim_min)
            bar.console.print(
                f"{row.sim_min:6.1f} min  wall {row.wall_s:7.0f} s  RSS {row.rss_mb:7.1f} MiB  "
                f"heap {row.heap_in_use_mb:7.2f} MiB  {row.py_blocks} blocks  "
                f"{row.samples_per_s:.2f} samples/s  {row.samples} samples",
                highlight=False,
            )

        res = run_soak(
            env, minutes, method, seed, every, warmup, cache_dir=cache, progress=report,
            max_growth_mb_per_h=max_growth, out=out, command=command,
        )  # fmt: skip
    paths = write_soak(res, out)
    lo, hi = res.growth_ci95_mb_per_h
    console.print(
        f"RSS growth after {warmup:g} min warm-up {res.growth_mb_per_h:+.2f} MiB per simulated "
        f"hour (95 % [{lo:+.2f}, {hi:+.2f}]; C heap in use {res.heap_growth_mb_per_h:+.2f}); "
        f"wrote {', '.join(str(p) for p in paths.values())}",
        highlight=False,
    )
    console.print(verdict_line(res).replace("**", ""), highlight=False)
    if res.passed is False:
        raise typer.Exit(1)


@app.command()
def navigate(
    env: str = typer.Option("env2", help="Simulated environment (env1, env2, env3)."),
    condition: str = typer.Option("online", help="offline or online (the shifted domain)."),
    method: str = typer.Option("eru", help="mean, off, ft, er, mir or eru."),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the world, the sensors, the learner and planner."
    ),
    offline: Path | None = typer.Option(
        None, help="Off model (arte offline --out); default: trained on the cached offline tour."
    ),
    max_time: float = typer.Option(
        180.0, min=1.0, max=MAX_DURATION_S, help="Simulated seconds before a timeout."
    ),
    out: Path = typer.Option(Path("runs/navigate"), help="Folder of summary.json, imu.npz, PNG."),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the offline samples."),
    rerun: Path | None = typer.Option(
        None,
        help="Also write a Rerun log (FILE.rrd: scans, costmaps, trajectory; needs rerun-sdk); "
        "open it with `rerun FILE.rrd`.",
    ),
    prior: Path | None = typer.Option(
        None,
        help="A map kept from an earlier tour from the same start (a tour's <set>-map.npz in "
        "the cache), priced by the model and fused into the planner's map (docs/navigation.md).",
    ),
) -> None:
    """Drive start to goal: ARTE's costmap, RRTx on the global costmap, MPPI along the path."""
    import contextlib
    import sys
    from dataclasses import replace

    from arte.core.errors import InputError
    from arte.runners.episode import NavigateConfig, run_navigation
    from arte.runners.episode_files import write_navigation

    writable_dir(out)
    writable_dir(cache, "--cache")
    if offline is not None and not offline.is_file():
        raise InputError(f"--offline {offline}: no such file")
    prior_map = None
    if prior is not None:
        from arte.runners.prior_map import PriorMap

        try:
            prior_map = PriorMap.load(prior)
        except InputError as exc:
            raise InputError(f"--prior: {exc}") from exc
    cfg = replace(NavigateConfig(), max_time_s=max_time)
    with contextlib.ExitStack() as stack:
        log = None
        if rerun is not None:
            from arte.io.rerun_log import RerunLog

            writable_file(rerun, "--rerun")
            log = stack.enter_context(RerunLog(rerun))
        with Progress(console=console) as bar:
            task = bar.add_task(f"navigate {env}/{condition} {method} s{seed}", total=max_time)
            res = run_navigation(
                env, condition, method, seed, offline, cfg, cache,
                progress=lambda t, total: bar.update(task, completed=t), rerun=log,
                status=lambda line: bar.console.print(line, highlight=False, markup=False),
                prior=prior_map,
            )  # fmt: skip
    res.settings["command"] = "arte " + " ".join(sys.argv[1:])
    paths: dict[str, Path] = dict(write_navigation(res, out))
    if rerun is not None:
        paths["rerun"] = rerun
    pmi = res.pmi.get("top5", {}).get("z", float("nan"))
    console.print(
        f"{'success' if res.success else 'FAILED'}: {res.message} after {res.time_s:.1f} s, "
        f"{res.path_length_m:.1f} m driven, {res.goal_distance_m:.1f} m from the goal; "
        f"PMI-abs-Top5% z {pmi:.3f}; {res.samples} samples, {res.replans} replans; "
        f"wrote {', '.join(str(p) for p in paths.values())}"
    )
    if not res.success:
        raise typer.Exit(1)


def _click_exceptions() -> list[Any]:
    """The modules of click's exception types: typer's own copy of click (typer >= 0.20
    vendors it as `typer._click`) and click itself (older typer), whichever are present."""
    import importlib

    mods = []
    for name in ("typer._click.exceptions", "click.exceptions"):
        with contextlib.suppress(ImportError):
            mods.append(importlib.import_module(name))
    return mods


def _finite_floats(command: Any) -> None:
    """Every float option of the `arte` tree refuses nan and ±inf (typer's ranges let nan and,
    with no maximum, inf through): one rule, here, instead of one check per option."""
    import math

    def walk(cmd: Any) -> None:
        for sub in getattr(cmd, "commands", {}).values():
            walk(sub)
        for param in getattr(cmd, "params", ()):
            if str(param.bare_type()) == "float":
                param.callback = _finite_callback(param.callback, math.isfinite)

    walk(command)


def _finite_callback(inner: Any, isfinite: Callable[[float], bool]) -> Any:
    def check(ctx: Any, param: Any, value: Any) -> Any:
        values = value if isinstance(value, list | tuple) else [value]
        for v in values:
            if isinstance(v, float) and not isfinite(v):
                raise typer.BadParameter(f"{v} is not a finite number", ctx=ctx, param=param)
        return inner(ctx, param, value) if inner is not None else value

    return check


def cli() -> None:
    """The `arte` executable: the typer app, with every error a user can cause as one clean
    line on stderr and exit status 2: a bad option or value (click's usage errors, which typer
    would draw as a box of five lines), ARTE's own errors and the system's (a full disk, a
    folder that vanished). Ctrl-C is 130; a command or group given no arguments prints its
    help."""
    from arte.core.errors import ArteError

    mods = _click_exceptions()
    usage = tuple(m.UsageError for m in mods)
    clicks = tuple(m.ClickException for m in mods)
    aborts = (typer.Abort, *(m.Abort for m in mods if hasattr(m, "Abort")))
    no_args = tuple(m.NoArgsIsHelpError for m in mods if hasattr(m, "NoArgsIsHelpError"))

    def fail(text: str, code: int) -> None:
        from arte.cli.paths import remove_created

        remove_created()  # the output folders checked before the error, if still empty
        text = " ".join(text.split())
        Console(stderr=True).print(f"[bold red]error:[/] {text}", highlight=False, soft_wrap=True)
        raise SystemExit(code) from None

    command = typer.main.get_command(app)
    _finite_floats(command)
    try:
        code = command.main(standalone_mode=False)
    except no_args as exc:  # `arte`, `arte sim`: the help, as click would show it
        if exc.ctx is not None:
            typer.echo(exc.ctx.get_help())
        raise SystemExit(0) from None
    except usage as exc:  # BadParameter, NoSuchOption, MissingParameter, ...
        where = exc.ctx.command_path if exc.ctx is not None else "arte"
        fail(f"{where}: {exc.format_message()} (see {where} --help)", exc.exit_code)
    except clicks as exc:
        fail(exc.format_message(), exc.exit_code)
    except aborts:
        fail("interrupted", 130)
    except (ArteError, OSError) as exc:
        fail(str(exc), 2)
    code = code if isinstance(code, int) else 0
    if code != 0:  # a command that failed on its own (typer.Exit): its empty folders go too
        from arte.cli.paths import remove_created

        remove_created()
    raise SystemExit(code)


if __name__ == "__main__":
    cli()
