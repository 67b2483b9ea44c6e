"""`arte bench ...`: speed benchmarks."""

from __future__ import annotations

import json

import typer
from rich.console import Console
from rich.table import Table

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
    """Grid map insertion (points/s) and layer latency (ms) against a numpy bincount reference."""
    from arte.bench.mapping import run

    res = run(points=points, runs=runs)
    if as_json:
        typer.echo(json.dumps(res.to_dict()))
        return
    t = Table(title=f"grid map, {res.map_cells} cells, {res.points:,} points, median of {res.runs}")
    t.add_column("measure", no_wrap=True, min_width=44)
    t.add_column("value", justify="right")
    t.add_row("insert, ours (M points/s, 1 thread)", f"{res.points_per_s / 1e6:.1f}")
    t.add_row("insert, numpy bincount (M points/s)", f"{res.reference_points_per_s / 1e6:.1f}")
    t.add_row("ratio", f"{res.ratio:.1f}x")
    t.add_row(
        f"layers + C_n + constraint, {res.layers_threads} threads (ms)", f"{res.layers_ms:.2f}"
    )
    t.add_row("layers + C_n + constraint, 1 thread (ms)", f"{res.layers_ms_1thread:.2f}")
    console.print(t, width=100)
