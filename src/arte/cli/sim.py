"""`arte sim ...`: preview a world, check the simulator's speed and sensor rates."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from arte.core.errors import ArteError

app = typer.Typer(
    help="The MuJoCo simulator: environments, preview, speed check.", no_args_is_help=True
)
console = Console()


def _fail(exc: ArteError) -> None:
    console.print(f"[red]error:[/red] {exc}")
    raise typer.Exit(code=2)


@app.command()
def preview(
    env: str = typer.Option("env2", help="Environment: env1, env2 or env3."),
    condition: str = typer.Option("online", help="Condition: offline or online."),
    seed: int = typer.Option(0, help="Seed of the terrain."),
    out: Path = typer.Option(Path("preview.png"), help="PNG file to write."),
) -> None:
    """Draw a top view: terrain height, vegetation, rocks, ground types, start, goal, routes."""
    from arte.sim import make_world
    from arte.sim.config import LidarConfig
    from arte.sim.preview import draw_preview

    try:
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
    seconds: float = typer.Option(20.0, min=1.0, help="Simulated seconds to drive."),
    seed: int = typer.Option(0, help="Seed of the terrain and the noise."),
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
