"""An episode's files: `write_navigation` writes what `arte.runners.episode.navigate` returned
(summary.json, imu.npz, trajectory.npz, trajectory.png)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from arte.core.io import atomic_write_json
from arte.runners.episode import NavigationResult


def write_navigation(result: NavigationResult, out: str | os.PathLike[str]) -> dict[str, Path]:
    """summary.json, imu.npz, trajectory.npz and trajectory.png under `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arte.viz.figures import COLORBAR_LABEL, draw_costmap, frame_labels

    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    paths = {k: d / n for k, n in (("summary", "summary.json"), ("imu", "imu.npz"),
                                   ("trajectory", "trajectory.npz"), ("png", "trajectory.png"))}  # fmt: skip
    # strict JSON: a PMI of a run that never moved is undefined (null), never NaN
    atomic_write_json(paths["summary"], result.summary(), nan_as_null=True)
    imu = result.imu
    np.savez_compressed(paths["imu"], stamps_s=imu.stamps_s, linear_acceleration=imu.linear_acceleration,
                        angular_velocity=imu.angular_velocity)  # fmt: skip
    np.savez_compressed(paths["trajectory"], true_xy=result.true_xy, odom_xy=result.odom_xy)
    cm = result.costmap
    o2w = result.odom_to_world
    fig, ax = plt.subplots(figsize=(9, 7))
    im = draw_costmap(ax, cm, (o2w.position[0], o2w.position[1], o2w.yaw_rad))
    for name, route in result.routes.items():
        r = np.asarray(route)
        ax.plot(r[:, 0], r[:, 1], "--", lw=1, color="0.85", label=f"route {name}")
    ax.plot(result.true_xy[:, 0], result.true_xy[:, 1], "-", color="white", lw=2.2)
    ax.plot(result.true_xy[:, 0], result.true_xy[:, 1], "-", color="crimson", lw=1.4,
            label="driven (truth)")  # fmt: skip
    if result.boundary_xy:
        b = np.asarray(result.boundary_xy + result.boundary_xy[:1])
        ax.plot(b[:, 0], b[:, 1], ":", color="k", lw=1.2, label="mission boundary")
    ax.plot(*result.start_xy, "o", color="white", mec="k", label="start")
    ax.plot(*result.goal_xy, "*", color="gold", mec="k", ms=14, label="goal")
    s = result.settings
    ax.set_title(f"{s.get('env', '')} {s.get('condition', '')} {s.get('method', '')} "
                 f"seed {s.get('seed', '')}: {result.message}, {result.time_s:.0f} s, "
                 f"{result.path_length_m:.1f} m")  # fmt: skip
    frame_labels(ax, "world")
    xs = np.concatenate([result.true_xy[:, 0], [result.goal_xy[0]]])
    ys = np.concatenate([result.true_xy[:, 1], [result.goal_xy[1]]])
    for route in result.routes.values():
        xs = np.concatenate([xs, np.asarray(route)[:, 0]])
        ys = np.concatenate([ys, np.asarray(route)[:, 1]])
    ax.set_xlim(xs.min() - 3, xs.max() + 3)
    ax.set_ylim(ys.min() - 3, ys.max() + 3)
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.colorbar(im, ax=ax, shrink=0.7, label=COLORBAR_LABEL)
    fig.tight_layout()
    fig.savefig(paths["png"], dpi=110)
    plt.close(fig)
    return paths
