"""ERU's λ and τ searched honestly (issue 29): a grid chosen on selection seeds, confirmed on
others, against ER and MIR, on Table III (MNIST-5k) or the terrain stream.

ERU (the paper's Algorithm 1) adds λ·exp(σ/τ)·‖θ‖² to the cross-entropy, σ the detached mean
predictive entropy of the batch: an entropy-scaled weight decay. The search:

- Phase 1, selection: ERU at every (λ, τ) of the grid (default λ ∈ {1e-4, 1e-3, 1e-2, 1e-1} ×
  τ ∈ {0.5, 2, 8}), and ER and MIR beside it, on the selection seeds (default 0, 1) and every
  selection cell (Table III: noise, blur, occlusion at memory 1000 by default, to bound the
  compute; terrain: from Off and random init at memory 500). Score: the mean final accuracy
  over the cells and seeds, ± its standard error over the seeds; the selected setting is the
  best score (ties: the smaller λ).
- Phase 2, confirmation, once phase 1 is complete: the selected ERU, ER, MIR (and ERU at the
  old default λ = 1e-4, τ = 2 when another is selected) on the confirmation seeds (default
  10-14) and every cell (Table III: memory 100 and 1000). Reported: ERU − ER and ERU − MIR
  paired by seed and cell, per cell and pooled, mean ± standard error, the pairs each side won,
  and a plain verdict ("beats": the pooled mean above twice its standard error).
- Seeds 5-9 are refused (the project keeps them for an independent check) unless the plan
  allows them.

Each benchmark runs through its own study's spec and run function (`benchmarks`: `RunSpec` and
`ocl.run.run_one`; `TerrainSpec` and `terrain_ocl.run.run_one`), on the sweep engine as a
`Study` (`study.SearchStudy`), resumable, one JSON per run in `<out>/runs/`; `report` rewrites
eru_search.md, eru_search.json and eru_search.png after every run. The command is
`arte experiment eru-search` (docs/learning.md, "Searching λ and τ").
"""

from __future__ import annotations

import importlib
from typing import Any

from arte.experiments.eru_search.benchmarks import Benchmark, Table3, Terrain
from arte.experiments.eru_search.plan import (
    BENCHMARKS,
    CONFIRM_SEEDS,
    DEFAULT_LAMBDAS,
    DEFAULT_TAUS,
    OLD_DEFAULT,
    RESERVED_SEEDS,
    SELECTION_SEEDS,
    Arm,
    Cell,
    SearchPlan,
)

_LAZY = {
    "Paired": "selection",
    "Planned": "selection",
    "Score": "selection",
    "SearchState": "selection",
    "paired": "selection",
    "scores": "selection",
    "select": "selection",
    "verdict": "selection",
    "render": "report",
    "write_report": "report",
    "SearchStudy": "study",
    "run_search": "study",
}
"""Names from the modules that import scipy and matplotlib: loaded on first use, so that the
command checks its arguments and prints its first line quickly."""


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BENCHMARKS",
    "CONFIRM_SEEDS",
    "DEFAULT_LAMBDAS",
    "DEFAULT_TAUS",
    "OLD_DEFAULT",
    "RESERVED_SEEDS",
    "SELECTION_SEEDS",
    "Arm",
    "Benchmark",
    "Cell",
    "Paired",
    "Planned",
    "Score",
    "SearchPlan",
    "SearchState",
    "SearchStudy",
    "Table3",
    "Terrain",
    "paired",
    "render",
    "run_search",
    "scores",
    "select",
    "verdict",
    "write_report",
]
