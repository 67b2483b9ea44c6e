"""The studies' specs are bounded like every other setting (core/limits.py): a size past its
bound, a seed out of range or a thread count of a million is one ConfigError naming the field."""

from __future__ import annotations

import pytest

from arte.core.errors import ConfigError
from arte.experiments.evaluate import EvalConfig
from arte.experiments.ocl.spec import RunSpec
from arte.experiments.table2 import Table2Spec

BAD = [
    (lambda: RunSpec("mnist5k", "noise", 100, "er", -1), "RunSpec.seed"),
    (lambda: RunSpec("mnist5k", "noise", 100, "er", 2**70), "RunSpec.seed"),
    (lambda: RunSpec("mnist5k", "noise", 10**9, "er", 0), "RunSpec.memory"),
    (lambda: RunSpec("mnist5k", "noise", 100, "er", 0, threads=10**6), "RunSpec.threads"),
    (lambda: RunSpec("mnist5k", "noise", 100, "er", 0, nf=0), "RunSpec.nf"),
    (lambda: RunSpec("mnist5k", "noise", 100, "er", 0, lr=float("nan")), "RunSpec.lr"),
    (lambda: RunSpec("mnist5k", "noise", 100, "er", 0, batch_size=0), "RunSpec.batch_size"),
    (lambda: Table2Spec("env2", "eru", 0, places=10**6), "Table2Spec.places"),
    (lambda: Table2Spec("env2", "eru", 2**63 - 1), "Table2Spec.trial"),
    (lambda: Table2Spec("env2", "eru", 0, max_time_s=1e9), "Table2Spec.max_time_s"),
    (lambda: Table2Spec("env2", "eru", 0, n_boot=10**9), "Table2Spec.n_boot"),
    (lambda: EvalConfig(seeds=(2**70,)), "EvalConfig.seeds"),
    (lambda: EvalConfig(workers=0), "EvalConfig.workers"),
    (lambda: EvalConfig(offline_samples=10**7), "EvalConfig.offline_samples"),
]


@pytest.mark.parametrize(("make", "field"), BAD, ids=[b[1] + f"-{i}" for i, b in enumerate(BAD)])
def test_a_bad_study_setting_is_refused_by_name(make, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        make()


def test_the_defaults_and_the_papers_settings_construct():
    RunSpec("mnist5k", "noise", 1000, "eru", 4)
    Table2Spec("env3", "eru", 4)
    EvalConfig()
