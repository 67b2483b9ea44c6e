"""The main demo (`make demo`): in env1 after the rain, the Off model and ARTE each drive from
start to goal. The rain washed the fines out of env1's gravel road: it looks as before to the
LiDAR but now feels the worst, so a robot that has learned this should leave the road for a
detour band, and one that has not should not.

It is one trial of the Table II study (`arte.experiments.table2`, docs/table2.md), short:

1. two scripted tours, one of env1's offline condition and one of its online condition (after
   the change), collect the self-supervised samples (C_r felt while the wheels cross the
   patches the LiDAR saw, and the far views of the same places); the probe measures the felt
   cost at `places` places chosen before any model ran (the truth, which only scores). The
   three run in parallel processes and are cached. 500 samples a tour (the paper's): the tour
   drives the north detour, the road and the south detour in turn, so the online tour ARTE
   learns from covers every band the report prices (250 ended on the road);
2. the Off model learns the offline tour; ARTE starts from it and learns the online tour with
   ERU, one sample per cycle as the live loop does;
3. both drive env1's online world from its start to its goal at the same time (one process
   each): RRTx plans on the costmap the method makes, MPPI tracks, ARTE keeps learning. Both
   start from the map of the online tour (`runners.prior_map`, Table II's `--prior tour`:
   every scan of that tour, priced by the drive's own model), so each plans against the whole
   stretch ahead and not only against what its local map has seen;
4. the report (`report.md`, `report.json`) answers whether the routes and the PMI differ: the
   band each drive took and why, from the measurement: what each planner map says the road,
   the strips beside it and the detours cost, and the planner's functional ∫ (1 + w·c) ds on
   that map of the driven path, of the road's straight line and of the map's own optimum
   (`table2.routes.route_costs`);
   the PMI table (the paper's Table II for one env and one trial) with a block-bootstrap 95 %
   interval of PMI-abs-Top5% z per drive (`metrics.pmi.pmi_interval`); the drive's success,
   time and path length; the costmaps against the probe's truth with bootstrap 95 %
   intervals; and `fig5_<env>.png`: the trajectories on the final costmaps with the
   constraint map; `env_offline.png` and `env_online.png` draw the two conditions.

On the sweep engine (issue 32): the two drives are runs of the Table II study (a `Table2Spec`
each, `run_table2`), stored as its records (`runs/<key>.json`, `maps/`), so `arte experiment
table2 --out <out>` can extend them and a rerun with the same settings does not drive them
again; `DemoStudy` is the study `arte.sweep.run_study` runs (after the tours and the truth,
which `run_demo` collects first), its report written by `write_report`: Table II's
(`table2.md`, Fig. 5) after every drive, the demo's (`report.json`, `report.md`) once both
are stored. With 2 or more workers the drives run at once as Ray tasks, their progress sent to
the bars through a Ray queue.

The package: `study` (`DemoStudy`, `run_demo`) and `report` (`demo_report`, the typed
`DemoReport`, its Markdown).
"""

from arte.experiments.arte_demo.report import DEMO_METHODS, DemoReport, DemoRun, demo_report
from arte.experiments.arte_demo.study import DemoResult, DemoStudy, drive, run_demo

__all__ = [
    "DEMO_METHODS",
    "DemoReport",
    "DemoResult",
    "DemoRun",
    "DemoStudy",
    "demo_report",
    "drive",
    "run_demo",
]
