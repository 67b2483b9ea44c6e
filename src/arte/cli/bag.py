"""`arte bag ...`: look into ROS bags (ROS1 .bag, ROS2 .mcap / .db3 / folder) without ROS."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.table import Table

from arte.core.errors import ArteError

if TYPE_CHECKING:
    from arte.io.rerun_log import RerunLog
    from arte.io.stream import Cycle
    from arte.pipeline import Arte, CycleResult

app = typer.Typer(help="ROS bags: what a bag holds, and ARTE run over one.", no_args_is_help=True)
console = Console()


def _fail(exc: ArteError) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def process_command(bag: Path, topics: dict[str, str | None]) -> str:
    """The `arte bag process` line for `bag` with the chosen topics (missing ones as <...>)."""
    parts = ["arte", "bag", "process", shlex.quote(str(bag))]
    for role in ("points", "imu", "odom"):
        topic = topics.get(role)
        parts += [f"--{role}", shlex.quote(topic) if topic else f"<{role} topic>"]
    return " ".join(parts)


@app.command()
def info(
    bag: Path = typer.Argument(
        ..., help="The bag: file.bag, file.mcap, file.db3 or a rosbag2 folder."
    ),
) -> None:
    """Topics with their type, message count and rate; the topics ARTE would read."""
    from arte.io.bags import bag_info, suggest_topics

    try:
        summary = bag_info(bag)
    except ArteError as exc:
        _fail(exc)
        return
    table = Table(title=f"{bag} ({summary.format}, {summary.duration_s:.1f} s, "
                  f"{summary.message_count:,} messages)")  # fmt: skip
    table.add_column("topic")
    table.add_column("type")
    table.add_column("count", justify="right")
    table.add_column("rate (Hz)", justify="right")
    for t in summary.topics.values():
        table.add_row(t.topic, t.msgtype, f"{t.count:,}", f"{t.rate_hz:.1f}")
    console.print(table)
    if summary.damage is not None:
        Console(stderr=True).print(
            f"[red]damaged:[/red] {summary.damage.describe()}; the counts above are up to there",
            highlight=False, soft_wrap=True, markup=True,
        )  # fmt: skip
    chosen = suggest_topics(summary)
    for role, topic in chosen.items():
        console.print(f"--{role:<7} {topic or '[red]none of the type[/red]'}", highlight=False)
    console.print(process_command(bag, chosen), highlight=False, soft_wrap=True, markup=False)


@app.command()
def process(
    bag: Path = typer.Argument(
        ..., help="The bag: file.bag, file.mcap, file.db3 or a rosbag2 folder."
    ),
    points: str | None = typer.Option(
        None, help="PointCloud2 topic [default: /os1_cloud_node/points]."
    ),
    imu: str | None = typer.Option(None, help="Imu topic [default: /imu/data]."),
    odom: str | None = typer.Option(None, help="Odometry topic [default: /odometry/filtered]."),
    method: str | None = typer.Option(None, help="mean, off, ft, er, mir or eru [default: eru]."),
    offline: Path | None = typer.Option(None, help="Off model (arte offline --out); not for mean."),
    config: Path | None = typer.Option(
        None, help="YAML settings, the node's layout (robot geometry under arte.robot, ...)."
    ),
    out: Path = typer.Option(Path("runs/bag"), help="Folder of dataset, costmaps, state, summary."),
    overwrite: bool = typer.Option(
        False,
        help="Replace an earlier run in --out (else such an --out is refused): once every "
        "argument is checked it is moved aside, and removed when the new run has saved its "
        "summary.",
    ),
    snapshot_every: float = typer.Option(
        10.0, min=0.1, help="Costmap snapshot every N bag seconds."
    ),
    rerun: Path | None = typer.Option(
        None, help="Also log points, costmap, trajectory to FILE.rrd."
    ),
) -> None:
    """Run ARTE over a bag as the live node would: self-supervised dataset, costmap snapshots
    (PNG + npz), learned state and summary.json in --out.

    Exit status: 0 complete; 2 nothing done (bad arguments, unreadable bag, --out holds an
    earlier run); 3 no samples made; 4 partial (a damaged bag read up to the damage, or an
    error mid-run); 130 Ctrl-C, 143 SIGTERM. Whatever the status, --out holds what was done
    and summary.json says how far it got ("status", "reason", "damage", "drops")."""
    import sys
    from dataclasses import replace

    from arte.cli.paths import writable_file
    from arte.cli.progress import Progress
    from arte.cli.ros import load_yaml
    from arte.core.settings import from_mapping
    from arte.pipeline import load_offline
    from arte.pipeline import method as method_info
    from arte.ros.node import NodeSettings
    from arte.runners.bag_run import check_out, rerun_logger, run_bag
    from arte.runners.observer import Observer, each_cycle

    logs: list[RerunLog] = []
    try:
        check_out(out, overwrite)  # changes nothing: --out is touched once all is checked
        settings = from_mapping(NodeSettings, load_yaml(config) if config else {})
        topics = replace(
            settings.topics,
            **{k: v for k, v in {"points": points, "imu": imu, "odom": odom}.items() if v},
        )
        cfg = settings.arte if method is None else replace(settings.arte, method=method)
        off_path = offline or (Path(settings.offline) if settings.offline else None)
        needs_offline = method_info(cfg.method).needs_offline
        if needs_offline and off_path is None:
            from arte.core.errors import InputError

            raise InputError(
                f"--method {cfg.method} needs the Off model: --offline FILE (arte offline --out), "
                f"or --method mean"
            )
        off = load_offline(off_path) if needs_offline and off_path else None
        observers: list[Observer[Cycle]] = []
        if rerun is not None:
            from arte.io.rerun_log import RerunLog

            writable_file(rerun, "--rerun")
            rrd = rerun

            def on_cycle(c: Cycle, res: CycleResult, arte: Arte) -> None:
                if not logs:  # opened at the first cycle: after the bag and topics are checked
                    logs.append(RerunLog(rrd, application_id="arte-bag"))
                rerun_logger(logs[0]).cycle(c, res, arte)

            observers.append(each_cycle(on_cycle))

        with Progress(console=console, transient=True) as bar:
            task = bar.add_task(f"{bag.name} {cfg.method}", total=None)
            run, code, paths = run_bag(
                bag, out, topics, cfg, off, settings.base_frame, settings.stream, snapshot_every,
                overwrite=overwrite, command="arte " + " ".join(sys.argv[1:]),
                progress=lambda done, total: bar.update(task, completed=done, total=total),
                observers=observers,
            )  # fmt: skip
    except ArteError as exc:
        _fail(exc)
        return
    finally:
        for log in logs:
            log.close()
    report(run, paths)
    if code:
        raise typer.Exit(code=code)


def report(run: object, paths: dict[str, Path]) -> None:
    """The end of `arte bag process`: counts, every drop, where a bag broke, why a run
    stopped or made no sample, the files written."""
    from arte.runners.bag import BagRun

    assert isinstance(run, BagRun)
    s = run.summary()
    err = Console(stderr=True)
    p95 = s["cycle_ms"]["p95"]
    console.print(
        f"{s['status']}: {s['cycles']} cycles, {s['scans']} scans, {s['samples']} samples, "
        f"{s['learning_steps']} learning steps in {s['wall_s']:.1f} s; "
        f"cycle p95 {'n/a' if p95 is None else f'{p95:.1f} ms'}",
        highlight=False,
    )
    drops = s["drops"]
    if drops:
        for stage, counts in drops.items():
            items = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
            console.print(
                f"dropped / events ({stage}): " + ", ".join(f"{k} {v:,}" for k, v in items),
                highlight=False, soft_wrap=True,
            )  # fmt: skip
    else:
        console.print("dropped / events: none", highlight=False)
    if run.damage is not None:
        err.print(f"[red]damaged:[/red] {run.damage.describe()}", highlight=False, soft_wrap=True)
    elif run.status != "complete" and run.reason:
        err.print(f"[red]stopped:[/red] {run.reason}", highlight=False, soft_wrap=True)
    if s["samples"] == 0:
        err.print(f"[red]{run.no_samples_reason()}[/red]", highlight=False, soft_wrap=True)
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}", highlight=False)
