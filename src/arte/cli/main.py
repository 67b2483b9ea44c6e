"""Entry point of the `arte` command."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress

from arte import __version__
from arte.cli import bench

app = typer.Typer(
    help="ARTE: adaptive robot traversability estimation (self-supervised online continual learning).",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(bench.app, name="bench")
console = Console()


def _version(value: bool) -> None:
    if value:
        typer.echo(f"arte {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """ARTE command line."""


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Folder the images and summary go to."),
    scans: int = typer.Option(12, min=1, max=200, help="LiDAR scans taken along the drive."),
    seed: int = typer.Option(0, help="Seed of the terrain and the sensor noise."),
) -> None:
    """Build a grid map from LiDAR scans of a synthetic terrain and draw its layers as PNG."""
    from arte.experiments.mapping_demo import run_mapping_demo

    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("scanning", total=scans)
        res = run_mapping_demo(
            out, scans=scans, seed=seed, progress=lambda k, n: bar.update(task, completed=k)
        )
    console.print(
        f"{res.scans} scans, {res.points:,} points, {res.known_fraction:.0%} of the map observed, "
        f"{res.lethal_cells} lethal cells"
    )
    for p in res.images:
        console.print(f"  wrote {p}")


if __name__ == "__main__":
    app()
