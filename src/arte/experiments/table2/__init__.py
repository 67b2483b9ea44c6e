"""`arte experiment table2`: the paper's Table II (and Fig. 5) in the simulator, on the sweep
engine.

One run is one (env, method, trial); the trial is the seed of everything in the run: the
worlds, the sensors' noise, the Off model's initialisation, the learner's draws, RRTx and MPPI.
All methods of a trial share it, so their runs differ by the method alone (paired by trial in
the report). The protocol follows §V-A:

1. **Off**: the Off model is trained on the first `offline_samples` (500) samples of the cached
   offline tour of (env, trial) (`runners.samples.cached_offline_model`, collected once if
   missing; the model trained once and kept beside the set). Its C_r classes (bins) are the trial's classes for every method, Mean included
   (for the truth and the accuracy).
2. **Online data** (FT, ER, MIR, ERU = ARTE): the learner starts from the Off model and first
   learns from the first `online_samples` (500) samples of the cached online tour of the same
   world (the scripted roaming tour of (env, "online", trial), as `arte evaluate` learns from
   its online drive). The cached set keeps no cycle boundaries, so each sample is replayed as
   one cycle's arrival: `add_samples([s])` then `process()`, the live loop's queue and batching
   (a step whenever `min_online_batch` samples wait, of at most `max_online_batch`: 50 steps
   of 10 at the defaults). Mean and Off learn nothing; Off stays frozen.
3. **Navigation**: `navigate` from the start to the goal of the `online` world (RRTx on the
   fused global costmap, MPPI along the path, `max_time_s` of simulated time), the learners
   learning on from the samples the drive makes. PMI (max, top1, top5 × z, roll, pitch, yaw),
   success, time and path length come from it. Every scan ARTE placed is also inserted into a
   map of the whole world (`evaluate.world_grid_map`; an observer of the loop,
   `run.seen_map_observer`), for step 4.
4. **Costmap against the truth** (`evaluate`'s scoring): `places` (60) places of the world chosen
   from the trial alone before any model ran (`evaluate.choose_places`), their felt cost probed
   in a copy of the online world (`data.truth.cached_truth`, cached per world under the cache
   folder) on the class scale of the trial's bins; scored are the final model's footprint
   costmap over everything the run saw (`final`) and the planner's fused global costmap at the
   end (`planner`): Spearman and MAE with bootstrap 95 % intervals (`data.scoring.score`). Mean's
   cost is the C_n average, not a class: its MAE is not on that scale.
5. **Model accuracy after the run** on samples it never learned from: the online and offline
   tours of the world of seed `trial + 1` (`holdout_seed`), of the same env: adaptation (the
   online condition) and forgetting (the offline condition). Accuracy is the C_r class of the
   model's most probable class (Mean: its cost read on the class scale) against the sample's
   class under the trial's bins; MAE is the expected cost's (class / (K - 1)) against the
   sample's class level; Spearman its rank correlation with the felt cost. The same is kept for
   the sets learned from, and after step 2 (before the drive).
6. **Artifacts**: `<out>/maps/<key>.npz`: both costmaps of step 4 (`data.costmaps`'s format), the driven trajectory (truth, world frame; odometry), the odom -> world
   transform at the end, the start and the goal: Fig. 5's data.

The oracle methods (`spec.ORACLES`) are not methods of `Arte`: the loop drives in Mean mode
with its local costmap replaced by each terrain class's true felt cost (`experiments.oracle`),
probed in the online world (`oracle`, the bound) or in the offline world of the same env and
seed (`offline-oracle`: the best a model that never learns online can do; Offline Oracle −
Oracle is what adapting can win). They learn nothing and have no model accuracy.

The package: `spec` (what a run is: `Table2Spec`, `study_specs`), `records` (what a run
measured: `Table2Run`, typed, and its JSON), `run` (`run_table2(spec)`, the engine's run
function; `Table2Study(out, specs, command)` is the study on the engine, which
`arte.sweep.run_study` runs: resumable, Ray tasks for `workers > 1` or a `ray_address`, and
the report rewritten after every run), `report`
(`write_table2(results, out)`: `table2.md`, `table2.json`), `routes` (the bands a drive took and
their costs) and `fig5` (`fig5_<env>.png`).
"""

from arte.experiments.table2.records import StoredRun, Table2Run
from arte.experiments.table2.report import write_table2
from arte.experiments.table2.routes import band_costs, route_band
from arte.experiments.table2.run import (
    Table2Study,
    model_accuracy,
    prepare_cache,
    run_into,
    run_table2,
    seen_map_observer,
    store,
)
from arte.experiments.table2.spec import (
    ENVS,
    OFFLINE_ORACLE,
    ORACLE,
    ORACLES,
    PMI_LABELS,
    PMI_METRICS,
    RESULT_VERSION,
    STUDY_METHODS,
    Table2Spec,
    is_oracle,
    label,
    study_specs,
)

__all__ = [
    "ENVS",
    "OFFLINE_ORACLE",
    "ORACLE",
    "ORACLES",
    "PMI_LABELS",
    "PMI_METRICS",
    "RESULT_VERSION",
    "STUDY_METHODS",
    "StoredRun",
    "Table2Run",
    "Table2Spec",
    "Table2Study",
    "band_costs",
    "is_oracle",
    "label",
    "model_accuracy",
    "prepare_cache",
    "route_band",
    "run_into",
    "run_table2",
    "seen_map_observer",
    "store",
    "study_specs",
    "write_table2",
]
