"""The constraint map against the simulator's truth: does it tell vegetation from rock?

Each run drives one route of one environment (scripted pure pursuit on the true pose, as the
offline collection does) through ARTE's own loop (`Arte.process`: odometry, the scan in the
LiDAR frame, the extrinsic; footprint supervision on the odometry pose), and every
`snapshot_every`-th scan it takes the map's lethal mask into the world frame. Only the scoring
reads the truth (the terrain's rocks and vegetation, `odom_to_world`); nothing of it feeds the
map.

- **Obstacle**: a rock at least `obstacle_height_m` tall (0.2 m: the Husky's wheels climb about
  0.2 m and its body clears 0.13 m; every rock of the rock fields is 0.2-0.5 m, the trail
  stones 3-7 cm are not obstacles). Its footprint is the terrain's rock nodes (height above
  the ground > 3 cm) within 1.2 radii of its centre (the dome's outer support).
- **Precision**: of all lethal area, summed over the snapshots, the fraction whose cell centre
  lies within `margin_m` (0.3 m) of an obstacle's footprint. Also reported against the rocks
  taller than `recall_height_m` only (`precision_tall`: a 0.2-0.25 m rock counts as free).
- **Recall**: of the rocks taller than `recall_height_m` (the lethal height, 0.25 m: those the
  map is meant to mark) whose centre lies within `near_path_m` (5 m) of the driven path, the
  fraction with a lethal cell on their footprint (grown by one cell, 5 cm) in a snapshot taken
  within `recall_window_m` (1 m, about 1 s of driving) of the robot's closest approach. (The
  snapshot nearest the closest approach alone, `recall_strict`, misses rocks beside the start:
  there the map is half a second old.)

`ConstraintStudy` runs envs x seeds x routes on the sweep engine (`arte.sweep.run_study`): one
record per run, `<out>/runs/<key>.json`, written atomically as it finishes; a rerun reuses the
finished runs of the same key and identity (every setting: `CMSpec`); every spec is checked
(an unknown env or route, a bad seed or map setting) before anything runs or is written; and
`<out>/constraint_map.json` and `.md` are rewritten before the first run, after each and at
the end, so an interrupted study's report names the runs it lacks (`arte experiment
constraint-map`, docs/constraint_map.md).

The package: `spec` (`CMSpec`, what a run is; `RunResult`, what it measured; the study's
specs), `run` (`measure_run`, `run_spec`, the engine's run function, and `ConstraintStudy`)
and `report` (`summarise`, `write_report`).
"""

from arte.experiments.constraint_map.report import summarise, write_report
from arte.experiments.constraint_map.run import ConstraintStudy, measure_run, run_spec
from arte.experiments.constraint_map.spec import (
    RESULT_VERSION,
    CMSpec,
    RunResult,
    check_record,
    stored_runs,
    study_specs,
)

__all__ = [
    "RESULT_VERSION",
    "CMSpec",
    "ConstraintStudy",
    "RunResult",
    "check_record",
    "measure_run",
    "run_spec",
    "stored_runs",
    "study_specs",
    "summarise",
    "write_report",
]
