"""`arte sim ...`: preview a world, check the simulator's speed and sensor rates, record a bag."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from arte.cli import values
from arte.cli.paths import writable_dir, writable_file
from arte.core.errors import ArteError
from arte.core.limits import MAX_DURATION_S, MAX_SEED

app = typer.Typer(
    help="The MuJoCo simulator: environments, preview, speed check, bag recording.",
    no_args_is_help=True,
)
console = Console()


def _fail(exc: ArteError) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


@app.command()
def preview(
    env: str = typer.Option("env2", help="Environment: env1, env2 or env3."),
    condition: str = typer.Option("online", help="Condition: offline or online."),
    seed: int = typer.Option(0, min=0, max=MAX_SEED, help="Seed of the terrain."),
    out: Path = typer.Option(Path("preview.png"), help="PNG file to write."),
) -> None:
    """Draw a top view: terrain height, vegetation, rocks, ground types, start, goal, routes."""
    from arte.sim import make_world
    from arte.sim.config import LidarConfig
    from arte.sim.preview import draw_preview

    try:
        writable_file(out)
        world = make_world(env, condition, seed, lidar=LidarConfig(enabled=False))
    except ArteError as exc:
        _fail(exc)
        return
    path = draw_preview(world, out)
    t = world.terrain
    console.print(
        f"{world.name}: {len(t.rocks)} rocks, {len(t.stones)} hidden stones, "
        f"{(t.vegetation >= 0).mean():.0%} vegetation; wrote {path}"
    )


@app.command()
def check(
    env: str = typer.Option("env2", help="Environment: env1, env2 or env3."),
    condition: str = typer.Option("online", help="Condition: offline or online."),
    seconds: float = typer.Option(
        20.0, min=1.0, max=MAX_DURATION_S, help="Simulated seconds to drive."
    ),
    seed: int = typer.Option(0, min=0, max=MAX_SEED, help="Seed of the terrain and the noise."),
    caster: str = typer.Option("numba", help="LiDAR ray caster: numba or mujoco (mj_multiRay)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Drive a scripted route; print the real-time factor and the measured sensor rates."""
    from arte.sim.check import run_check

    try:
        res = run_check(env, condition, seconds, seed, caster)
    except ArteError as exc:
        _fail(exc)
        return
    if as_json:
        typer.echo(json.dumps(res.as_dict()))
        return
    console.print(
        f"{env}/{condition}: {res.sim_seconds:.1f} s simulated in {res.wall_seconds:.2f} s "
        f"(real-time factor {res.real_time_factor:.2f}, CPU {res.cpu_real_time_factor:.2f}); "
        f"LiDAR {res.lidar_hz:.1f} Hz ({res.lidar_points_per_scan:.0f} points/scan), "
        f"IMU {res.imu_hz:.1f} Hz"
    )
    console.print(
        f"reference (bare mj_step, same model): {res.reference_steps_per_s:,.0f} steps/s = "
        f"real-time factor {res.reference_real_time_factor:.1f}; ratio {res.ratio_to_reference:.3f}; "
        f"load average {res.load_average_1min:.1f}"
    )


@app.command()
def learnability(
    env: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    seeds: str = typer.Option("0,1,2", help="Seeds, comma separated; the last is the test seed."),
    samples: int = typer.Option(500, min=50, help="Samples per env, condition and seed."),
    out: Path = typer.Option(Path("runs/learnability"), help="Folder of the table."),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the collected samples."),
    workers: int = typer.Option(2, min=1, help="Processes collecting samples."),
    off: bool = typer.Option(True, help="Also fit the Off model held out (offline condition)."),
) -> None:
    """What can be learned: a gradient-boosted reference on the patches, held out by seed."""
    import sys

    from arte.cli.progress import Progress
    from arte.experiments.learnability import (
        LearnabilityRow,
        learnability_table,
        off_fit,
        write_learnability,
    )
    from arte.experiments.reference import ReferenceResult
    from arte.runners.samples import collect_sets

    env_list = values.names(env, "--env")
    seed_list = values.seeds(seeds)
    if len(seed_list) < 2:
        raise typer.BadParameter("--seeds needs at least two seeds (train and test)")
    try:
        from arte.sim.envs import get_env

        for e in env_list:
            get_env(e)  # an unknown env, before any folder or sample
        writable_dir(out)
        writable_dir(cache, "--cache")
        with Progress(console=console) as bar:
            task = bar.add_task("collecting samples", total=1)
            sets = collect_sets(
                env_list, ("offline", "online"), seed_list, samples, cache, workers,
                progress=lambda d, n: bar.update(task, completed=d, total=n),
            )  # fmt: skip
            bar.add_task("fitting the references", total=None)
            rows = learnability_table(sets, seed_list[-1])
            if off:
                for e in env_list:
                    r = off_fit(sets, e, seed_list[-1])
                    ref = next(x.reference for x in rows if x.env == e and x.condition == "offline")
                    fit = ReferenceResult(r["spearman"], float("nan"), ref.n_train, ref.n_test,
                                          r["spearman_train"])  # fmt: skip
                    vs = r["spearman"] / ref.spearman
                    off_row = LearnabilityRow(
                        e, "Off model (offline)", fit, final_loss=r["final_loss"], vs_reference=vs
                    )
                    rows.append(off_row)
        md = write_learnability(rows, out, "arte " + " ".join(sys.argv[1:]))
    except ArteError as exc:
        _fail(exc)
        return
    console.print(md.read_text())


@app.command()
def record(
    out: Path = typer.Option(
        ..., help="Bag to write: run.bag (ROS1), run.mcap or run.db3 (ROS2), or a folder name."
    ),
    env: str = typer.Option("env2", help="Environment: env1, env2 or env3."),
    condition: str = typer.Option("online", help="Condition: offline or online."),
    seconds: float = typer.Option(
        30.0, min=0.1, max=MAX_DURATION_S, help="Simulated seconds to drive."
    ),
    seed: int = typer.Option(0, min=0, max=MAX_SEED, help="Seed of the terrain and the noise."),
    overwrite: bool = typer.Option(False, help="Replace an existing bag."),
) -> None:
    """Drive the scripted tour and record what the robot senses (LiDAR, IMU, odometry, TF) as a
    ROS bag under RELLIS-3D's topic names (see docs/bags.md). ARTE does not run."""
    from rich.progress import BarColumn, TextColumn, TimeElapsedColumn

    from arte.cli.progress import Progress
    from arte.runners.record import record as run_record

    if out.exists() and not overwrite:  # before the world is built: the flag, not the API's
        raise typer.BadParameter(f"--out {out} exists already: pass --overwrite to replace it")
    try:
        with Progress(
            TextColumn("[bold]recording[/bold] {task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
            TimeElapsedColumn(),
            console=console,
        ) as bar:
            task = bar.add_task(f"{env}/{condition} -> {out}", total=seconds)
            res = run_record(
                out, env, condition, seconds, seed, overwrite=overwrite,
                progress=lambda t, total: bar.update(task, completed=t),
            )  # fmt: skip
    except ArteError as exc:
        _fail(exc)
        return
    console.print(
        f"wrote {res.path}: {res.sim_time_s:.1f} s simulated"
        + (f", ended by {res.reason}" if res.reason != "time" else "")
    )
    for topic, n in sorted(res.counts.items()):
        console.print(f"  {topic:<28} {n:>7,} messages", highlight=False)
    console.print(f"robot settings for `--config`: {res.settings}", highlight=False)


def _seed_list(text: str, option: str, allow_reserved: bool) -> list[int]:
    """Seeds of `text`: comma separated integers or ranges a-b (inclusive), each once; a seed
    5-9 (kept for an independent check) only with `allow_reserved`. BadParameter otherwise."""
    from arte.experiments.table2.spec import RESERVED_SEEDS

    out: list[int] = []
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        lo, _, hi = item.partition("-")
        if not lo.isdigit() or (hi and not hi.isdigit()):
            raise typer.BadParameter(f"{option}: {item!r} is not a seed or a range a-b")
        a, b = int(lo), int(hi or lo)
        if b < a or b - a > 10_000:
            raise typer.BadParameter(f"{option}: the range {item!r} is empty or too long")
        for s in range(a, b + 1):
            if s in out:
                raise typer.BadParameter(f"{option}: seed {s} is given twice")
            out.append(s)
    if not out:
        raise typer.BadParameter(f"{option}: no seed given")
    reserved = sorted(set(out) & set(RESERVED_SEEDS))
    if reserved and not allow_reserved:
        raise typer.BadParameter(
            f"{option}: seeds {reserved} are kept for an independent check (5-9); "
            "pass --allow-reserved-seeds to use them"
        )
    return out


@app.command()
def benchmark(
    envs: str = typer.Option("env1,env2,env3", help="Environments, comma separated."),
    seeds: str = typer.Option(
        "10-14", help="Seeds (comma separated or a-b): tours, probes, drives."
    ),
    out: Path = typer.Option(Path("results/benchmark"), help="Folder of benchmark.md/.json/.png."),
    cache: Path = typer.Option(Path("runs/cache"), help="Cache of the sample sets and the truth."),
    samples: int = typer.Option(500, min=50, max=100_000, help="Samples a tour."),
    per_band: int = typer.Option(8, min=2, max=1000, help="Probes a band and seed."),
    drives: bool = typer.Option(
        True, help="Drive the Offline Oracle and the Oracle (Table II's runs, into OUT/drives)."
    ),
    tour_seeds: str | None = typer.Option(
        None, help="More seeds whose tour is driven without collecting (e.g. 15-24)."
    ),
    workers: int = typer.Option(2, min=1, max=256, help="Processes (tours, probes, drives)."),
    allow_reserved_seeds: bool = typer.Option(
        False, "--allow-reserved-seeds", help="Allow seeds 5-9 (kept for an independent check)."
    ),
) -> None:
    """Check the benchmark before any learner: each band's true felt cost offline and online,
    the route the planner's rule picks from them, the Oracles' drives, whether C_n tells the
    road from each detour (AUC), whether the band order is learnable, the reference's
    Spearman, and the tours (docs/sim.md, "The benchmark's check")."""
    import shlex
    import sys

    from arte.cli.progress import Progress
    from arte.experiments.benchmark import run_benchmark
    from arte.experiments.benchmark_report import write_benchmark
    from arte.experiments.table2.spec import RESERVED_SEEDS
    from arte.sim.envs import get_env

    seed_list = _seed_list(seeds, "--seeds", allow_reserved_seeds)
    if len(seed_list) < 2:
        raise typer.BadParameter("--seeds: the check holds out by seed: give at least two")
    tours = (
        _seed_list(tour_seeds, "--tour-seeds", allow_reserved_seeds)
        if tour_seeds is not None
        else []
    )
    env_list = values.names(envs, "--envs")
    try:
        for e in env_list:
            get_env(e)
        writable_dir(out)
        writable_dir(cache, "--cache")
        # the drives' held-out world is seed + 1: never a reserved seed
        heldout = not any(s + 1 in RESERVED_SEEDS for s in seed_list)
        with Progress(console=console) as bar:
            tasks: dict[str, object] = {}

            def progress(stage: str, done: int, total: int) -> None:
                if stage not in tasks:
                    tasks[stage] = bar.add_task(stage, total=total)
                bar.update(tasks[stage], completed=done, total=total)  # type: ignore[arg-type]

            result = run_benchmark(
                env_list, seed_list, cache, samples, per_band, workers,
                drives_out=out / "drives" if drives else None, tour_seeds=tours,
                heldout=heldout, progress=progress,
            )  # fmt: skip
        cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        md = write_benchmark(result, out, cmd)
    except ArteError as exc:
        _fail(exc)
        return
    console.print(md.read_text(), highlight=False, soft_wrap=True)
