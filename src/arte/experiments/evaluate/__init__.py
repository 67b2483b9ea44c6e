"""`arte evaluate`: every method's costmap after its online drive, scored against the truth.

Protocol, per environment and seed:

1. **Places, chosen before any model runs**: `places_per_env` places from the seed alone, the
   same number in each of five strata (the north band, the gap north of the centre, the centre
   band, the gap south of it, the south band), each stratum drawn half on its route's line (within
   0.6 m) and half off it (1.5-3 m away: terrain the robot saw but never drove), away from the
   world's edge. Lethal places (rocks) are kept: the probe's +inf scores as the top cost.
2. **Truth**: the probe drives the robot across each place in a copy of the online world
   (heading = the costmap's heading convention, mapped to the world) and measures C_r over the
   0.5 m the wheels cross (the label's own window and measure): the felt cost, never given to
   ARTE.
3. **Off model**: the offline tour of the seed (500 samples by default), its C_r classes and the
   Off model (`pipeline.train_offline`).
4. **One online drive**: ARTE's scripted tour of the online condition until `online_samples`
   samples; the map, the samples and the costmap in the odometry frame. The tour does not depend
   on the costmap, so every method sees the same stream: each learning method replays it with the
   live loop's batching (the samples of each cycle queued, then one `process()`), which gives the
   live loop's weights exactly (tested).
5. **Scores**: each method's footprint costmap over the map of everything seen online, read at
   the places mapped into the odometry frame with the simulator's odom -> world transform at the
   end of the drive; on the class scale (the truth's class under the Off bins, over K - 1);
   Spearman and MAE with bootstrap 95 % intervals per env and pooled (stratified by env and
   seed). Mean's cost is the C_n average, not a class: its MAE is not comparable.

On the sweep engine (issue 32): one run per (env, seed) case (`EvalSpec`, keyed
`<env>-s<seed>-off<n>-on<n>-p<n>`, its identity the env, the seed and the three sizes), its
record (`CaseResult`'s JSON) in the study's store, `<out>/runs/<key>.json`, written atomically
the moment the case is done; `EvalStudy` is the study `arte.sweep.run_study` runs (`evaluate`),
and its report (scores.md / .json / .png, cost_only/, cases.json) is rewritten before the first
case, after each and after a failure, the cases without a result listed at the end of
scores.md. `workers > 1` runs the cases as Ray tasks.

Resuming (issue 31): a rerun with the same env, seed and sizes skips a finished case. A rerun
with more `methods` computes only the missing methods' predictions: the store finds the case
partial (`check_case`), reports it as being completed, and the run (`run_spec`) takes the
stored truth instead of probing again and keeps the other methods' predictions (the online
drive runs again: the same stream). A record that cannot be read (cut short, not UTF-8, not a
case of that env and seed) is reported by name and its case recomputed: it holds nothing
usable.

The package: `case` (`EvalConfig`, `CaseResult`, `run_case`) and `study` (`EvalSpec`, the
store's checks, `run_spec`, `score_cases`, `write_evaluation`, `EvalStudy`, `evaluate`).
"""

from arte.experiments.evaluate.case import CaseResult, EvalConfig, run_case
from arte.experiments.evaluate.study import (
    RESULT_VERSION,
    EvalOutput,
    EvalSpec,
    EvalStudy,
    check_case,
    check_sound,
    evaluate,
    run_spec,
    score_cases,
    study_specs,
    write_evaluation,
)

__all__ = [
    "RESULT_VERSION",
    "CaseResult",
    "EvalConfig",
    "EvalOutput",
    "EvalSpec",
    "EvalStudy",
    "check_case",
    "check_sound",
    "evaluate",
    "run_case",
    "run_spec",
    "score_cases",
    "study_specs",
    "write_evaluation",
]
