"""Results unchanged run for run: three small runs (ER, MIR, ERU) through the sweep must give
the numbers the Table III code gave before it moved onto the sweep engine.

EXPECTED was produced by the original `arte.bench.ocl.runner.run_one` (commit 7678cc3, torch
2.13.0+cpu, one thread). The accuracy matrices are compared exactly; the mean loss, penalty and
entropy to 1e-9 relative, far below what any change of the stream, the model init or the learner
would move them, and above a last-bit difference of another CPU's kernels.
"""

from __future__ import annotations

import pytest

from arte.experiments.ocl.runner import RunSpec, run_sweep

SMALL = {"max_tasks": 3, "nf": 4, "train_per_task": 100, "test_per_task": 50}
SPECS = [
    RunSpec("mnist5k", "noise", 50, "er", 1, **SMALL),
    RunSpec("mnist5k", "blur", 50, "mir", 1, **SMALL),
    RunSpec("mnist5k", "occlusion", 50, "eru", 1, **SMALL),
]

EXPECTED = {
    "mnist5k-noise-m50-er-s1-lr0.03-T3-nf4-n100x50": {
        "accuracy_matrix": [[0.16, 0.2, 0.18], [0.16, 0.22, 0.18], [0.32, 0.42, 0.52]],
        "final_accuracy": 0.42,
        "forgetting": -0.18,
        "steps": 30,
        "mean_loss_last_task": 0.7724584445357323,
        "mean_penalty": 0.0,
        "mean_entropy": 1.0495651250084241,
    },
    "mnist5k-blur-m50-mir-s1-lr0.03-T3-nf4-n100x50": {
        "accuracy_matrix": [[0.28, 0.14, 0.16], [0.28, 0.14, 0.16], [0.46, 0.42, 0.16]],
        "final_accuracy": 0.3466666666666667,
        "forgetting": -0.22999999999999998,
        "steps": 30,
        "mean_loss_last_task": 1.1823311388492583,
        "mean_penalty": 0.0,
        "mean_entropy": 1.268399382630984,
    },
    "mnist5k-occlusion-m50-eru-s1-lr0.03-lam0.0001-tau2-T3-nf4-n100x50": {
        "accuracy_matrix": [[0.1, 0.18, 0.2], [0.1, 0.18, 0.26], [0.38, 0.36, 0.56]],
        "final_accuracy": 0.43333333333333335,
        "forgetting": -0.23,
        "steps": 30,
        "mean_loss_last_task": 1.1054147413998456,
        "mean_penalty": 0.07958219015927775,
        "mean_entropy": 1.3082808216412862,
    },
}


def test_three_small_runs_give_the_numbers_of_the_code_before_the_sweep_engine(tmp_path):
    results = run_sweep(SPECS, tmp_path, workers=1, progress=False)
    assert list(results) == list(EXPECTED)
    for key, want in EXPECTED.items():
        got = results[key]
        assert got["accuracy_matrix"] == want["accuracy_matrix"], key
        assert got["final_accuracy"] == want["final_accuracy"], key
        assert got["forgetting"] == pytest.approx(want["forgetting"], abs=1e-12), key
        assert got["steps"] == want["steps"], key
        for field in ("mean_loss_last_task", "mean_penalty", "mean_entropy"):
            assert got[field] == pytest.approx(want[field], rel=1e-9, abs=1e-12), (key, field)
