"""`arte bench ...`: speed benchmarks and the Table III image benchmark (whose sweep lives in
`arte.experiments.ocl`, on the shared sweep engine `arte.sweep`)."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from arte.cli import values
from arte.cli.paths import writable_dir
from arte.core.limits import MAX_SEED
from arte.learning.config import IMAGE_BENCHMARK_ERU_LAMBDA, IMAGE_BENCHMARK_ERU_TAU

app = typer.Typer(
    help="Speed benchmarks; each reports a plain reference and the ratio.", no_args_is_help=True
)
console = Console()


@app.command("mapping")
def mapping(
    points: int = typer.Option(1_000_000, min=1000, help="Points inserted per run."),
    runs: int = typer.Option(5, min=1, help="Timed runs (the median is reported)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Grid map insertion (points/s) and layer latency (ms) against two numpy bincount references
    (float64 and lean)."""
    from arte.bench.mapping import run

    res = run(points=points, runs=runs)
    if as_json:
        typer.echo(json.dumps(res.to_dict()))
        return
    t = Table(title=f"grid map, {res.map_cells} cells, {res.points:,} points, median of {res.runs}")
    t.add_column("measure", no_wrap=True, min_width=44)
    t.add_column("value", justify="right")
    for measure, value in res.rows():
        t.add_row(measure, value)
    console.print(t, width=100)


@app.command("pointcloud")
def pointcloud(
    repeats: int = typer.Option(20, min=1, help="Timed decodes of each (the median is reported)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """PointCloud2 decoding of a 16 × 1024 organised scan (x, y, z, intensity, ring, time) to
    (N, 3) float32: ours against sensor_msgs.point_cloud2.read_points on the same message."""
    from arte.bench.pointcloud import run

    res = run(repeats=repeats)
    if as_json:
        typer.echo(json.dumps(res))
        return
    t = Table(
        title=f"PointCloud2 {res['height']} × {res['width']}, point_step {res['point_step']}, "
        f"median of {res['repeats']}"
    )
    t.add_column("decoder", no_wrap=True, min_width=44)
    t.add_column("points", justify="right")
    t.add_column("ms", justify="right")
    t.add_row("ours (arte.io.read_xyz)", f"{res['ours_points']:,}", f"{res['ours_ms']:.3f}")
    t.add_row(
        "sensor_msgs.point_cloud2.read_points → array",
        f"{res['reference_points']:,}",
        f"{res['reference_ms']:.2f}",
    )
    t.add_row("ratio (reference ÷ ours)", "", f"{res['ratio']:.1f}x")
    console.print(t, width=100)


@app.command("learning")
def learning(
    steps: int = typer.Option(20, min=3, help="Timed steps per method (the median is reported)."),
    threads: int = typer.Option(1, min=1, help="torch intra-op threads."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Online-learning steps/s per method (Reduced ResNet18, 3×32×32, batch 10 + memory 10)
    against a bare hand-written torch ER loop."""
    from arte.bench.learning import run

    res = run(steps=steps, threads=threads)
    if as_json:
        typer.echo(json.dumps(res.to_dict()))
        return
    t = Table(title=f"Reduced ResNet18, 3×32×32, 10 + 10, {threads} thread(s), median of {steps}")
    for col in ("method", "step, ms", "samples/s", "step ÷ ER step"):
        t.add_column(col, justify="right")
    for m, ms in res.step_ms.items():
        t.add_row(
            m.upper(), f"{ms:.1f}", f"{res.samples_per_s[m]:.1f}", f"{res.relative_to_er[m]:.2f}"
        )
    t.add_row(
        "bare torch ER",
        f"{res.reference_er_step_ms:.1f}",
        f"{res.reference_er_samples_per_s:.1f}",
        "",
    )
    t.add_row("bare torch ER, channels-last", f"{res.reference_cl_er_step_ms:.1f}", "", "")
    console.print(t)
    console.print(
        f"ER ours ÷ bare torch ER (samples/s): {res.er_ratio:.2f}; "
        f"÷ the channels-last bare loop: {res.er_ratio_cl:.2f}"
    )


@app.command("ocl")
def ocl(
    out: Path = typer.Option(..., help="Output folder: runs/<key>.json, the table, results.json."),
    dataset: str = typer.Option("mnist5k", help="mnist5k, mini_imagenet or core50_ni."),
    corruption: str = typer.Option(
        "noise,blur,occlusion", help="Comma-separated corruptions ('none' for core50_ni)."
    ),
    memory: str = typer.Option("100,1000", help="Comma-separated memory sizes (examples)."),
    methods: str = typer.Option("er,mir,eru", help="Comma-separated: ft, er, mir, eru."),
    seeds: int = typer.Option(5, min=1, help="Seeds 0..seeds-1."),
    workers: int = typer.Option(1, min=1, help="Ray CPUs (local cluster); 1: in-process."),
    ray_address: str | None = typer.Option(None, help="Join this Ray cluster instead."),
    device: str = typer.Option("cpu", help="torch device of each run (cpu or cuda)."),
    lr: float | None = typer.Option(
        None, help="SGD learning rate [default: IMAGE_BENCHMARK_LR, 0.03, tuned: docs/learning.md]."
    ),
    eru_lambda: float = typer.Option(
        IMAGE_BENCHMARK_ERU_LAMBDA, help="ERU λ (searched: docs/learning.md)."
    ),
    eru_tau: float = typer.Option(
        IMAGE_BENCHMARK_ERU_TAU, help="ERU τ (searched: docs/learning.md)."
    ),
    max_tasks: int | None = typer.Option(None, min=1, max=10, help="Only the first tasks."),
    data_root: Path | None = typer.Option(None, help="Folder of the dataset files."),
    nf: int = typer.Option(20, min=1, help="Reduced ResNet18 width (20; less: quick checks)."),
    train_per_task: int | None = typer.Option(None, min=1, help="Quick checks: images/task."),
    test_per_task: int | None = typer.Option(None, min=1, help="Quick checks: test images/task."),
    channels_last: bool = typer.Option(
        False, help="Opt-in channels-last memory format where it is safe (BENCHMARKS.md)."
    ),
) -> None:
    """Table III: domain-incremental OCL, final accuracy mean (std) over seeds. Resumable.

    The study is `arte.experiments.ocl` on the sweep engine (`arte.sweep`)."""
    from arte.experiments.ocl import OclStudy, sweep_specs
    from arte.learning.config import IMAGE_BENCHMARK_LR
    from arte.sweep import run_study

    writable_dir(out)

    specs = sweep_specs(
        dataset,
        values.names(corruption, "--corruption"),
        values.ints(memory, "--memory", 1, 10**7),
        values.names(methods, "--methods"),
        seeds,
        lr=IMAGE_BENCHMARK_LR if lr is None else lr,
        eru_lambda=eru_lambda,
        eru_tau=eru_tau,
        max_tasks=max_tasks,
        device=device,
        nf=nf,
        train_per_task=train_per_task,
        test_per_task=test_per_task,
        data_root=str(data_root) if data_root is not None else None,
        channels_last=channels_last,
    )
    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    results = run_study(OclStudy(out, tuple(specs), cmd), specs, workers, ray_address)
    console.print(
        f"{len(results)}/{len(specs)} runs finished; table: {out / f'table3_{dataset}.md'}"
    )


@app.command("ocl-tune")
def ocl_tune(
    out: Path = typer.Option(..., help="Output folder of the tuning runs."),
    dataset: str = typer.Option("mnist5k", help="mnist5k or mini_imagenet."),
    workers: int = typer.Option(1, min=1, help="Ray CPUs (local cluster); 1: in-process."),
) -> None:
    """Choose lr (ER, MIR) then ERU's λ, τ on the first two tasks only; prints the scores."""
    writable_dir(out)
    from arte.experiments.ocl import OclStudy, tuning
    from arte.sweep import run_study

    cmd = "arte " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    stage1 = tuning.lr_specs(dataset)
    res1 = run_study(OclStudy(out / "lr", tuple(stage1), cmd), stage1, workers)
    s1 = tuning.scores(stage1, res1)
    mir_lr = tuning.best(s1, "mir")[0]
    stage2 = tuning.eru_specs(mir_lr, dataset)
    res2 = run_study(OclStudy(out / "eru", tuple(stage2), cmd), stage2, workers)
    s2 = tuning.scores(stage2, res2)
    t = Table(title="first two tasks, memory 100, seed 0: accuracy averaged over corruptions")
    for col in ("method", "lr", "λ", "τ", "accuracy"):
        t.add_column(col)
    for (m, lr_, lam, tau), v in sorted({**s1, **s2}.items()):
        t.add_row(m, f"{lr_:g}", f"{lam:g}", f"{tau:g}", f"{v:.4f}")
    console.print(t)
    console.print(
        f"best: ER lr {tuning.best(s1, 'er')[0]:g}, MIR lr {mir_lr:g}, "
        f"ERU (lr, λ, τ) {tuning.best(s2, 'eru')}"
    )


@app.command("cycle")
def cycle(
    cycles: int = typer.Option(100, min=5, help="Timed cycles of the default configuration."),
    sweep: bool = typer.Option(True, help="Also 200x200 and 800x800 maps and stride 1."),
    cores: int = typer.Option(
        0, min=0, max=256, help="Cores of the loop (0: its share of the machine, the default)."
    ),
    parallel_learning: bool | None = typer.Option(
        None,
        "--parallel-learning/--serial-learning",
        help="The learning step beside the costmap on the helper thread (default: with 2 cores).",
    ),
    map_threads: int = typer.Option(1, min=1, help="numba threads of the map kernels."),
    costmap_threads: int = typer.Option(1, min=1, help="torch threads of the costmap pass."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Latency of each stage of the ARTE loop (map insert, supervision, ERU step, costmap)
    and of the whole cycle, p50 and p95; plain references for the map-sized stages."""
    from arte.bench.cycle import Threads, run

    threads = Threads(map_threads, costmap_threads, parallel_learning, cores)
    res = run(cycles=cycles, sweep=sweep, threads=threads)
    if as_json:
        typer.echo(json.dumps(res))
        return
    t = Table(title=f"ARTE cycle (ms), the loop on {res['cores']} core(s)")
    for col in (
        "map",
        "stride",
        "cycle p50",
        "cycle p95",
        "insert p95",
        "layers p95",
        "supervision p95",
        "learning p95",
        "costmap p95",
        "ref insert",
        "ref costmap",
    ):
        t.add_column(col, justify="right", no_wrap=True)
    rows: list[dict] = res.get("sweep") or []  # type: ignore[assignment]
    for r in rows:
        p95 = r["stage_p95_ms"]
        t.add_row(
            f"{r['map_cells']}²",
            str(r["stride_cells"]),
            f"{r['cycle_p50_ms']:.1f}",
            f"{r['cycle_p95_ms']:.1f}",
            f"{p95.get('map_insert', float('nan')):.1f}",
            f"{p95.get('map_layers', float('nan')):.1f}",
            f"{p95.get('supervision', float('nan')):.2f}",
            f"{p95.get('learning', float('nan')):.1f}",
            f"{p95.get('costmap', float('nan')):.1f}",
            f"{r['reference_insert_p50_ms']:.1f}",
            f"{r['reference_costmap_p50_ms']:.1f}",
        )
    if not rows:
        t.add_row(
            "400²",
            "5",
            f"{res['cycle_p50_ms']:.1f}",
            f"{res['cycle_p95_ms']:.1f}",
            "",
            "",
            "",
            "",
            "",
            "",
        )
    console.print(t, width=140)
    if "full_stage_p50_ms" in res:  # the loop before issue 32, same run
        f50, f95 = res["full_stage_p50_ms"], res["full_stage_p95_ms"]
        assert isinstance(f50, dict) and isinstance(f95, dict)
        console.print(
            f"before issue 32 (one core, whole recompute), same run: cycle p50 / p95 {res['full_cycle_p50_ms']:.1f} / "
            f"{res['full_cycle_p95_ms']:.1f} ms, costmap {f50.get('costmap', float('nan')):.1f}"
            f" / {f95.get('costmap', float('nan')):.1f} ms; ours ÷ it: costmap p50 "
            f"{res['costmap_speedup_p50']:.2f}x, cycle p50 {res['cycle_speedup_p50']:.2f}x; "
            f"passes {res['costmap_passes']}; largest costmap difference "
            f"{res['costmap_max_abs_diff']:.1e}"
        )
    console.print(
        f"the work: CPU {res['cycle_cpu_p50_ms']:.1f} / {res['cycle_cpu_p95_ms']:.1f} ms a cycle "
        f"(p50 / p95, every thread), so on {res['cores']} core(s) no cycle of it under "
        f"{res['cycle_floor_p50_ms']:.1f} / {res['cycle_floor_p95_ms']:.1f} ms; the default "
        f"configuration (min_online_batch {res['default_min_online_batch']}, a step in "
        f"{res['default_learning_cycles']} of {res['cycles']} cycles): cycle p50 / p95 "
        f"{res['default_cycle_p50_ms']:.1f} / {res['default_cycle_p95_ms']:.1f} ms, CPU "
        f"{res['default_cycle_cpu_p50_ms']:.1f} / {res['default_cycle_cpu_p95_ms']:.1f} ms"
    )


@app.command("planner")
def planner(
    changes: int = typer.Option(30, min=0, help="Costmap changes on the path (and as many off)."),
    solve_s: float = typer.Option(
        3.0, min=0.1, max=3600.0, help="Longest initial solve (seconds)."
    ),
    seed: int = typer.Option(
        0, min=0, max=MAX_SEED, help="Seed of the map, the sampler and the changes."
    ),
    first_samples: int = typer.Option(
        4000, min=1, help="Samples of the first solve (the closed loop's initial_samples)."
    ),
    maps: Path | None = typer.Option(
        None,
        help="A Table II store's maps folder (e.g. results/table2/maps): the first solve on "
        "each saved planner map too.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """RRTx on a 400 × 400 synthetic costmap against scipy's 8-connected grid Dijkstra, same run:
    initial solve to 1.05 × the grid optimum, the closed loop's first solve (a sample count,
    warm-started from a coarse grid), replanning latency on and off the path."""
    from arte.bench.planner import run

    if maps is not None and not maps.is_dir():
        raise typer.BadParameter(f"{maps} is not a folder", param_hint="--maps")
    res = run(
        seed=seed, changes=changes, solve_s=solve_s, first_samples=first_samples, maps_dir=maps
    )
    if as_json:
        typer.echo(json.dumps(res.to_dict()))
        return
    t = Table(title=f"RRTx, {res.map_cells}² map, grid optimum {res.grid_cost:.1f}")
    t.add_column("measure", no_wrap=True, min_width=44)
    t.add_column("value", justify="right")
    t.add_row("grid reference: scipy Dijkstra, from scratch (ms)", f"{res.grid_ms:.0f}")
    t.add_row("RRTx: time to ≤ 1.05 × grid optimum (s)", f"{res.time_to_1_05_s:.2f}")
    t.add_row(
        f"RRTx: cost ÷ grid optimum at 1 s ({res.samples_at_1s} samples)", f"{res.ratio_at_1s:.3f}"
    )
    t.add_row(
        f"first solve, {res.first_solve_samples} samples, warm start: cost ÷ optimum (s)",
        f"{res.first_solve_ratio:.3f} ({res.first_solve_s:.2f})",
    )
    t.add_row(
        "  without the warm start: cost ÷ optimum (s)",
        f"{res.first_solve_cold_ratio:.3f} ({res.first_solve_cold_s:.2f})",
    )
    for env, e in res.table2.items():
        t.add_row(
            f"first solve on Table II maps, {env} ({e['maps']:.0f}): median / worst",
            f"{e['ratio_median']:.3f} / {e['ratio_worst']:.3f}",
        )
        t.add_row(
            f"  within 1.05: {e['within_1_05']:.0f}/{e['maps']:.0f}; cold median / worst",
            f"{e['cold_ratio_median']:.3f} / {e['cold_ratio_worst']:.3f}",
        )
        t.add_row("  seconds, median / max", f"{e['seconds_median']:.2f} / {e['seconds_max']:.2f}")
    for kind in ("on", "off"):
        d = res.to_dict()
        t.add_row(
            f"replan, change {kind} the path, p50 / p95 (ms)",
            f"{d[f'replan_{kind}_p50_ms']:.1f} / {d[f'replan_{kind}_p95_ms']:.1f}",
        )
        t.add_row(
            f"  cost ÷ new grid optimum, p50 / max ({kind})",
            f"{d[f'replan_{kind}_ratio_p50']:.3f} / {d[f'replan_{kind}_ratio_max']:.3f}",
        )
    t.add_row("grid reference replan, from scratch, p50 (ms)", f"{res.grid_replan_p50_ms:.0f}")
    console.print(t, width=100)


@app.command("tracker")
def tracker(
    commands: int = typer.Option(100, min=5, help="Timed commands per configuration."),
    one_thread: bool = typer.Option(True, help="Also 2000 x 56 on 1 torch thread."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """MPPI tracker latency per command, p50 and p95: ours against pytorch_mppi's MPPI (the
    `bench` extra) with the same kinematics and cost, at 2000 x 56 and 1000 x 30."""
    from arte.bench.tracker import run

    res = run(commands=commands, one_thread=one_thread)
    if as_json:
        typer.echo(json.dumps(res))
        return
    if res["reference"] is None:
        console.print("pytorch_mppi is not installed (pip install -e '.[bench]'): ours only")
    t = Table(title=f"MPPI command latency (ms), {commands} commands; target p95 <= 20 ms")
    for col in (
        "samples x steps",
        "threads",
        "ours p50",
        "ours p95",
        "ref p50",
        "ref p95",
        "ratio p50",
    ):
        t.add_column(col, justify="right", no_wrap=True)
    rows: list[dict] = res["rows"]  # type: ignore[assignment]

    def f(v: object) -> str:
        return "" if v is None else f"{v:.1f}"

    for r in rows:
        t.add_row(
            f"{r['samples']} x {r['horizon']}",
            str(r["threads"]),
            f(r["ours_p50_ms"]),
            f(r["ours_p95_ms"]),
            f(r["reference_p50_ms"]),
            f(r["reference_p95_ms"]),
            f(r["ratio_p50"]),
        )
    console.print(t, width=110)
