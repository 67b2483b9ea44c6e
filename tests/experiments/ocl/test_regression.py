"""Results unchanged run for run: three small runs (ER, MIR, ERU) through the sweep engine (its
store, its resume, its JSON round trip) give exactly the numbers of the run function called
directly, in the same process on the same machine.

The numbers themselves are not compared with ones recorded elsewhere: a 30-step run of a
ResNet on 50 test images is chaotic, and last-bit differences between CPUs' kernels (AVX2
against AVX-512) moved an accuracy from 0.42 to 0.58.
"""

from __future__ import annotations

import math

from arte.experiments.ocl import RunSpec, run_one
from tests.experiments.ocl._study import run_table3

SMALL = {"max_tasks": 3, "nf": 4, "train_per_task": 100, "test_per_task": 50}
SPECS = [
    RunSpec("mnist5k", "noise", 50, "er", 1, **SMALL),
    RunSpec("mnist5k", "blur", 50, "mir", 1, **SMALL),
    RunSpec("mnist5k", "occlusion", 50, "eru", 1, **SMALL),
]
DETERMINISTIC = (
    "accuracy_matrix",
    "final_accuracy",
    "forgetting",
    "steps",
    "mean_loss_last_task",
    "mean_penalty",
    "mean_entropy",
)


def test_the_sweep_gives_the_numbers_of_the_run_called_directly(tmp_path):
    results = run_table3(SPECS, tmp_path, workers=1, progress=False)
    assert list(results) == [s.key() for s in SPECS]
    for spec in SPECS:
        got, want = results[spec.key()], run_one(spec)
        for field in DETERMINISTIC:
            assert got[field] == want[field], (spec.key(), field)
        assert math.isfinite(got["mean_loss_last_task"]) and got["steps"] == 30
        assert len(got["accuracy_matrix"]) == 3
        assert all(0.0 <= a <= 1.0 for row in got["accuracy_matrix"] for a in row)
    again = run_table3(SPECS, tmp_path, workers=1, progress=False)  # resumed from the store
    assert again == results
