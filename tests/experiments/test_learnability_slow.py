"""The simulator's learnability and shift targets (issues 8 and 22), as slow tests.

Within each env x condition, trained on seeds 0-3 and tested on seed 4, a gradient-boosted
reference on the patches reaches Spearman >= 0.6 with C_r (>= 0.45 in env2's online condition,
whose change, softness and fines, a LiDAR cannot see: issue 22); and the shift is real: the
reference trained offline and scored online is at least 0.3 below one trained online, in each
env. The Off model held out within the offline condition reaches 0.9 x the reference. `arte sim
learnability --seeds 0,1,2,3,4` prints the same figures. Samples are cached in runs/cache
(ARTE_CACHE overrides).

Status (2026-12-18, the plane-fit C_n and the pooled, ordinal Π_θ; results/archive/learnability_planefit,
`pytest -m slow tests/experiments/test_learnability_slow.py`): 4 of 12 pass. The reference
reaches 0.6 in env1 online (0.71) and env2 offline (0.70), not in env1 offline (0.43), env2
online (0.33), env3 (0.43 / 0.41); the shift is 0.09 / -0.01 / 0.23; the Off model reaches
0.99 / 0.98 x the reference in env1 / env2, 0.80 x in env3. docs/arte.md says why. They stay
failing tests on purpose: a target, not a regression check.
"""

from __future__ import annotations

import os

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("sklearn")

from arte.experiments.learnability import learnability_table, off_fit
from arte.runners.samples import collect_sets

ENVS = ("env1", "env2", "env3")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sets():  # type: ignore[no-untyped-def]
    cache = os.environ.get("ARTE_CACHE", "runs/cache")
    return collect_sets(ENVS, ("offline", "online"), (0, 1, 2, 3, 4), 500, cache, workers=2)


@pytest.fixture(scope="module")
def rows(sets):  # type: ignore[no-untyped-def]
    return learnability_table(sets, test_seed=4)


@pytest.mark.parametrize("env", ENVS)
@pytest.mark.parametrize("condition", ["offline", "online"])
def test_what_feels_different_looks_different(rows, env: str, condition: str) -> None:  # type: ignore[no-untyped-def]
    row = next(r for r in rows if r["env"] == env and r["condition"] == condition)
    target = 0.45 if (env, condition) == ("env2", "online") else 0.6
    assert row["spearman"] >= target, row


@pytest.mark.parametrize("env", ENVS)
def test_the_shift_is_real(rows, env: str) -> None:  # type: ignore[no-untyped-def]
    row = next(r for r in rows if r["env"] == env and r["condition"] == "offline->online")
    assert row["shift"] >= 0.3, row


@pytest.mark.parametrize("env", ENVS)
def test_the_off_model_fits(sets, rows, env: str) -> None:  # type: ignore[no-untyped-def]
    ref = next(r for r in rows if r["env"] == env and r["condition"] == "offline")
    assert off_fit(sets, env, test_seed=4)["spearman"] >= 0.9 * ref["spearman"]
