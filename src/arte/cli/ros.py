"""`arte ros ...`: ARTE as a live ROS1 node."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from arte.core.errors import ArteError

app = typer.Typer(help="ARTE on a robot: the live ROS1 node.", no_args_is_help=True)
console = Console()


def _fail(exc: BaseException) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def load_yaml(path: Path) -> dict[str, Any]:
    """A settings file: a mapping (empty file: no settings). ConfigError, one line, if it
    cannot be read, is not UTF-8, not YAML or not a mapping (`arte.core.settings`)."""
    from arte.core.settings import load_settings_file

    return load_settings_file(path, "--config")


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = (
            _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
        )
    return out


@app.command(
    "node",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
)
def node(
    ctx: typer.Context,
    config: Path | None = typer.Option(
        None, "--config", help="YAML settings (NodeSettings layout); ROS parameters override it."
    ),
    name: str = typer.Option("arte", help="Node name."),
    rerun: Path | None = typer.Option(
        None, help="Log points, costmap, uncertainty and trajectory to FILE.rrd (or ~rerun)."
    ),
) -> None:
    """Run ARTE on live topics: PointCloud2, Imu, Odometry and tf in; costmap, uncertainty
    (nav_msgs/OccupancyGrid) and /diagnostics out; ~save_state service. ROS remappings and
    private parameters (`_arte/method:=er`) may follow."""
    from arte.core.settings import from_mapping
    from arte.ros._rospy import ros_module

    try:
        rospy = ros_module("rospy")
        file_settings = load_yaml(config) if config is not None else {}
        rospy.init_node(name, argv=[sys.argv[0], *ctx.args], disable_signals=False)
        try:
            params = rospy.get_param("~")
        except KeyError:
            params = {}
        params = {k: v for k, v in dict(params).items() if k != "resolved"}  # our own output
        from arte.ros.node import ArteNode, NodeSettings, settings_dump

        merged = _deep_merge(file_settings, dict(params))
        if rerun is not None:
            from arte.cli.paths import writable_file

            merged["rerun"] = str(writable_file(rerun, "--rerun"))
        settings = from_mapping(NodeSettings, merged)
        arte_node = ArteNode(settings)
    except ArteError as exc:
        _fail(exc)
        return
    rospy.set_param("~resolved", settings_dump(settings))
    rospy.on_shutdown(arte_node.stop)
    arte_node.start()
    rospy.spin()
