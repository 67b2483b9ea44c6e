"""The learning step on a second thread gives the same results as the serial loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from arte.pipeline import Arte, ArteConfig, train_offline

from .synthetic import BEFORE, TYPES, mixed


def test_parallel_learning_is_identical_to_serial() -> None:
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    models = []
    for parallel in (False, True):
        arte = Arte(replace(ArteConfig(method="eru"), parallel_learning=parallel), off)
        rng = np.random.default_rng(4)
        for _ in range(6):
            arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
            res = arte.process()
            assert res.step is not None
        models.append(arte.model.state_dict())  # type: ignore[union-attr]
        arte.close()
    assert all(torch.equal(models[0][k], models[1][k]) for k in models[0])
