"""ERU on its own ground: FT, ER, MIR and ERU on the self-supervised terrain stream (issue 12).

The Table III protocol (`arte.experiments.ocl`) moved from corrupted images to the samples a
robot labels itself: six domain-incremental tasks, the offline and online conditions of the
three environments in driving order

    env1-offline, env1-online, env2-offline, env2-online, env3-offline, env3-online

each one cached sample set (`arte.runners.samples`: 500 {C_n patch, C_r} samples of
the roaming tour, in the order the robot collected them). Labels are the C_r classes.

Protocol (docs/learning.md, "Table III on the terrain stream", says why):

- Split: each set is cut into `round(1 / test_fraction)` contiguous blocks of the route (5 of
  100 samples); one block is the task's test set, the rest in stream order its training set,
  minus every training sample within `guard_m` of a test sample's odometry position (patches
  overlap along the route and the tour revisits places; never a random split).
- Seeds: run seed s reads the cache's sample sets of seed `s % data_seeds` and holds out block
  `n_blocks - 1 - (s // data_seeds) % n_blocks`: seeds 0-2 the last 20 % of three independent
  tours, seeds 3-4 the block before it of tours 0 and 1 (other test places and training data,
  the same tours). The learner seed, the model init and the Off model's seed are s.
- Bins: K = 10 equal-frequency C_r classes fitted once on the first task's training costs (as
  the Off model's are), fixed for all tasks, so a class means the same cost everywhere.
- Model: WheelPatchNet, `make_model(ArteConfig(seed=s))`. `init="off"` (the paper's ARTE):
  start from the Off model trained (`train_offline`, ArteConfig's Adam schedule) on task 0's
  training block; task 0 counts as learned by that fit, so row 0 of the accuracy matrix is
  the Off model and the online pass covers tasks 1-5, memory starting empty as in the loop.
  `init="random"`: a fresh model learns all six tasks online.
- Online: one pass over each task's training samples in stream order, batches of 10 (the
  loop's min/max_online_batch; a task's last batch may be smaller), one `observe` per batch;
  SGD lr `TerrainSpec.lr` (0.1 by default, Mai et al.'s and ArteConfig.ocl's before its
  held-out choice of 0.03; `--lr 0.03` runs the loop's rate), memory `TerrainSpec.memory`
  (500), memory batch 10, MIR subsample 50, ERU's λ and τ `TerrainSpec.eru_lambda` and
  `eru_tau` (1e-4 and 2 by default; `--eru-lambda`, `--eru-tau`). The report prints the lr,
  memory, λ and τ its runs were made with, read from their stored specs.
- After each task every task's test block is scored (the accuracy matrix); reported are the
  final average accuracy, the forgetting (`ocl.run.forgetting`) and the share predicted
  within one class of the label.
- References: `joint` trains the same model offline on the union of all six training blocks
  (the Off model's schedule; the upper bound of a stream that could be stored and shuffled);
  `gbdt` fits a HistGradientBoostingClassifier per task on its flattened training patches
  (what one task's data allow, no stream). Both report accuracy per task.

The study runs on the shared engine (`arte.sweep`) as a `Study`: `spec.TerrainSpec`
is its spec, `run.run_one` its run function (a `records.TerrainRun` as JSON),
`<out>/runs/<key>.json` the store (resume), and after each run `report.write_terrain_report`
rewrites terrain_ocl.md, terrain_ocl.json and terrain_ocl.png.
"""

from arte.experiments.terrain_ocl.records import OnlineScores, ReferenceScores, TerrainRun
from arte.experiments.terrain_ocl.report import (
    accuracy_figure,
    render_report,
    summarize,
    write_terrain_report,
)
from arte.experiments.terrain_ocl.run import (
    TerrainStudy,
    TerrainTask,
    block_split,
    load_tasks,
    run_one,
    run_record,
    store,
)
from arte.experiments.terrain_ocl.spec import (
    INITS,
    METHODS,
    REFERENCES,
    TASKS,
    TerrainSpec,
    terrain_specs,
)

__all__ = [
    "INITS",
    "METHODS",
    "REFERENCES",
    "TASKS",
    "OnlineScores",
    "ReferenceScores",
    "TerrainRun",
    "TerrainSpec",
    "TerrainStudy",
    "TerrainTask",
    "accuracy_figure",
    "block_split",
    "load_tasks",
    "render_report",
    "run_one",
    "run_record",
    "store",
    "summarize",
    "terrain_specs",
    "write_terrain_report",
]
