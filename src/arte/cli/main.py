"""Entry point of the `arte` command."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress, TaskID

from arte import __version__
from arte.cli import bench, sim

app = typer.Typer(
    help="ARTE: adaptive robot traversability estimation (self-supervised online continual learning).",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(bench.app, name="bench")
app.add_typer(sim.app, name="sim")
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
    out: Path = typer.Option(Path("runs/demo"), help="Folder the pictures and the report go to."),
    env: str = typer.Option("env2", help="Simulated environment (env1, env2, env3)."),
    offline_samples: int = typer.Option(500, min=20, help="Samples of the offline drive."),
    online_samples: int = typer.Option(300, min=10, help="Samples of the online drive."),
    probe_points: int = typer.Option(8, min=1, help="Ground-truth places per route band."),
    seed: int = typer.Option(0, help="Seed of the world, the sensors and the learner."),
    mapping_only: bool = typer.Option(
        False, "--mapping-only", help="Only build a grid map of a synthetic terrain and draw it."
    ),
    scans: int = typer.Option(12, min=1, max=200, help="Scans of the --mapping-only demo."),
) -> None:
    """Run ARTE in the simulator: learn env2's shift online with ERU; draw Off vs ARTE costmaps."""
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
    from arte.experiments.arte_demo import run_demo

    with Progress(console=console) as bar:
        tasks: dict[str, TaskID] = {}

        def progress(stage: str, done: float, total: float) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done, total=total)

        res2 = run_demo(out, env, offline_samples, online_samples, probe_points, seed, progress)
    r = res2.report
    console.print((res2.out_dir / "report.md").read_text())
    console.print(f"wrote {res2.out_dir}/ ({', '.join(r['images'])}), in {r['wall_s']:.0f} s")  # type: ignore[arg-type]


if __name__ == "__main__":
    app()
