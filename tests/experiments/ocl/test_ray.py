from __future__ import annotations

import json

import pytest

from arte.experiments.ocl import sweep_specs
from tests.conftest import require_or_skip
from tests.experiments.ocl._study import run_table3


@pytest.mark.ray
@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time
@pytest.mark.timeout(240)
def test_two_tasks_two_seeds_through_a_local_two_cpu_ray_cluster(tmp_path):
    try:
        import ray
    except ImportError:
        require_or_skip("ray is not installed (pip install -e '.[ocl]')")
    specs = sweep_specs(
        "mnist5k",
        ["noise"],
        [20],
        ["er"],
        2,
        max_tasks=2,
        nf=4,
        train_per_task=20,
        test_per_task=20,
    )
    results = run_table3(specs, tmp_path, workers=2, progress=False)
    assert not ray.is_initialized()  # the runner shuts its cluster down
    assert len(results) == 2
    assert "Runs finished: 2 of 2" in (tmp_path / "table3_mnist5k.md").read_text()
    for spec in specs:
        res = json.loads((tmp_path / "runs" / f"{spec.key()}.json").read_text())
        assert len(res["accuracy_matrix"]) == 2
    a, b = (results[s.key()]["accuracy_matrix"] for s in specs)
    assert a != b  # two seeds, two different runs
