"""Fig. 5: the costmaps of an Off and an ARTE run after the drive, in the world frame."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from arte.core.costmap import has_costmap, read_costmap
from arte.experiments.table2.records import StoredRun
from arte.experiments.table2.spec import NEW, Table2Spec, label
from arte.viz.figures import MapPanel, costmap_panels

FIG5_OBSTACLE_HEIGHT_M = 0.25
"""Fig. 5 marks the simulator's rocks taller than this (what the robot cannot drive over: the
constraint-map study's `obstacle_height_m`)."""


@functools.lru_cache(maxsize=8)
def _true_obstacles(env: str, trial: int) -> np.ndarray | None:
    """(M, 2) world (x, y) of the rocks taller than FIG5_OBSTACLE_HEIGHT_M in the online world
    of (env, trial), from the simulator (its truth, for the figure only); None where the
    simulator cannot be imported. Cached per process (a world takes seconds to build)."""
    try:
        from arte.sim import make_world
    except ImportError:  # the marks are optional: no simulator, no marks
        return None
    rocks = make_world(env, "online", trial).terrain.rocks
    pts = [(r.x, r.y) for r in rocks if r.height_m > FIG5_OBSTACLE_HEIGHT_M]
    return np.asarray(pts, np.float64).reshape(-1, 2)


def fig5(
    envs: Sequence[str],
    trials: Sequence[int],
    specs: Sequence[Table2Spec],
    results: Mapping[str, StoredRun],
    out: Path,
) -> list[Path]:
    """fig5_<env>.png in `out`, in the world frame: for the first of `trials` both the Off and
    the ARTE run of `results` (by key) finished with their maps (`out`/`maps`), a row per
    method of the final model's costmap over everything the run saw and the planner's map (the
    fused global costmap it drove on, at the end), each with its constraint map, drawn through the run's odom -> world transform at the end; the
    driven trajectory (truth) and the start and goal in the world frame, and the simulator's
    rocks taller than FIG5_OBSTACLE_HEIGHT_M (the true obstacles) as black crosses."""
    keys = {(s.env, s.method, s.trial): s.key() for s in specs}
    paths = []
    for env in envs:
        for trial in trials:
            found = {m: results.get(keys.get((env, m, trial), "")) for m in ("off", NEW)}
            recs = {m: r.run for m, r in found.items() if r is not None}
            files = {m: out / r.maps for m, r in recs.items() if r.maps}
            if len(files) < 2 or not all(f.is_file() for f in files.values()):
                continue
            panels = []
            rocks = _true_obstacles(env, int(trial))
            for m, f in files.items():
                r = recs[m]
                ending = "reached the goal" if r.success else r.reason
                name = f"{label(m)}: {ending}, {r.time_s:.0f} s, {r.path_length_m:.1f} m"
                with np.load(f) as z:
                    to_world = np.asarray(z["odom_to_world"], np.float64)
                    traj = np.asarray(z["true_xy"], np.float64)
                    marks = np.stack([z["start_xy"], z["goal_xy"]]).astype(np.float64)
                    for prefix, what in (
                        ("final", "final model's costmap"),
                        ("planner", "planner's map (driven on)"),
                    ):
                        if not has_costmap(z, prefix):
                            continue
                        panels.append(
                            MapPanel(
                                read_costmap(z, prefix),
                                f"{name}\n{what}",
                                traj,
                                marks,
                                to_world,
                                rocks,
                                f"rock > {FIG5_OBSTACLE_HEIGHT_M:g} m (truth)",
                            )
                        )
            title = (
                f"{env} online, trial {trial}, world frame: costmaps after the run (final "
                "model over everything seen; the planner's map); line: driven (truth)"
            )
            paths.append(costmap_panels(panels, out / f"fig5_{env}.png", title, ncols=2))
            break
    return paths


__all__ = ["FIG5_OBSTACLE_HEIGHT_M", "fig5"]
