"""Adaptation that re-ranks: does online learning re-order the places after the world changed?

Per environment and data seed s (docs/arte.md, "Adaptation"):

- the Off model (and its cost bins) is trained on seed s's offline tour (`train_offline`, the
  samples' far views included unless `views` is off);
- each online learner (FT, ER, MIR, ERU) is the loop's own (`Arte`, started from the Off
  model): it learns seed s's online tour in stream order, fed as the samples arrive driving
  (`runners.samples.replay_stream`: the loop's batches and its replay between arrivals,
  `ArteConfig.replay_steps`);
- after each count of samples in `counts` (0, 50, 100, 200, 500; 0 is the Off model; a tour
  that got stuck holds fewer, and a count above its size feeds it whole: `fed`) it is
  scored on seed s + 1's tours, places it never saw: the Spearman of its expected cost with C_r
  on the online tour (*adaptation*), on that tour's far views (*views*) and on the offline tour
  (*forgetting*), and the median expected cost of the online tour's samples and views in each
  route band (`BANDS`, by the sample's true world position: the simulator's truth, scoring only):
  what the planner's rule weighs;
- the reference (`method="reference"`, the gradient-boosted regressor of
  `arte.experiments.reference`) is trained on the same first n online samples (n >= 20, their
  own patches) and scored the same way: what those samples allow.

Runs are specs on the sweep engine (`AdaptationStudy`, run by `arte.sweep.run_study`): resumable, one JSON record per run under
`<out>/runs/`, and adaptation.md / adaptation.json / adaptation.png rewritten after each run.
A run's key names every setting of its identity (issue 31): a study with other `counts` (or
any other setting) is other runs, stored beside the older study's in the same `--out`, never
over them; the defaults keep the keys that stores written before had. A stored record whose
body is not a run of its spec (`check_record`) is reported and recomputed.

The package: `spec` (`AdaptSpec`, `adaptation_specs`, the typed record `AdaptRun` and its
check), `run` (`run_one`, the engine's run function, and `AdaptationStudy`) and `report`
(adaptation.md / .json / .png).
"""

from arte.experiments.adaptation.report import paired, summarize, targets, write_report
from arte.experiments.adaptation.run import AdaptationStudy, run_one
from arte.experiments.adaptation.spec import (
    BANDS,
    DEFAULT_COUNTS,
    LABELS,
    METHODS,
    RESULT_VERSION,
    AdaptRow,
    AdaptRun,
    AdaptSpec,
    EruSetting,
    adaptation_specs,
    check_record,
)

__all__ = [
    "BANDS",
    "DEFAULT_COUNTS",
    "LABELS",
    "METHODS",
    "RESULT_VERSION",
    "AdaptRow",
    "AdaptRun",
    "AdaptSpec",
    "AdaptationStudy",
    "EruSetting",
    "adaptation_specs",
    "check_record",
    "paired",
    "run_one",
    "summarize",
    "targets",
    "write_report",
]
