"""`arte bag ...`: look into ROS bags (ROS1 .bag, ROS2 .mcap / .db3 / folder) without ROS."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from arte.core.errors import ArteError

app = typer.Typer(
    help="ROS bags: what a bag holds (and, later, run ARTE on one).", no_args_is_help=True
)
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
    chosen = suggest_topics(summary)
    for role, topic in chosen.items():
        console.print(f"--{role:<7} {topic or '[red]none of the type[/red]'}", highlight=False)
    console.print(process_command(bag, chosen), highlight=False, soft_wrap=True, markup=False)
