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


def _init_node(rospy: Any, name: str, argv: list[str]) -> None:
    """rospy.init_node, saying first where it waits when no master answers yet (rospy waits
    silently); Ctrl-C while it waits is one line and exit 130, not rospy's traceback."""
    import os

    from arte.ros._rospy import ros_module

    uri = os.environ.get("ROS_MASTER_URI", "http://localhost:11311")
    try:
        online = ros_module("rosgraph").is_master_online(uri)
    except Exception:  # a probe only: init_node then says what is wrong
        online = True
    if not online:
        Console(stderr=True, soft_wrap=True).print(
            f"waiting for the ROS master at {uri} (start roscore; Ctrl-C to stop)", highlight=False
        )
    err = Console(stderr=True, soft_wrap=True)
    try:
        rospy.init_node(name, argv=argv, disable_signals=False)
    except (KeyboardInterrupt, rospy.exceptions.ROSException) as exc:
        # Ctrl-C while rospy waits for the master shuts rospy down, and init_node then raises
        # ROSInitException ("Failed to initialize time") or ROSInterruptException
        if isinstance(exc, KeyboardInterrupt) or rospy.is_shutdown():
            err.print(f"[red]interrupted[/red] while waiting for the ROS master at {uri}")
            raise typer.Exit(code=130) from None
        err.print(f"[red]error:[/red] the node could not start ({exc}); master {uri}")
        raise typer.Exit(code=2) from None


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
        _init_node(rospy, name, [sys.argv[0], *ctx.args])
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
