"""The probe's truth at places, read from its cache (no world is built for a cached one)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arte.pipeline.config import ArteConfig
from arte.runners import truth as truth_mod
from arte.runners.samples import cache_key
from arte.runners.truth import OracleTruth, cached_truth


def test_a_cached_truth_is_read_without_a_world(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    xy = np.array([[1.0, 2.0], [3.0, 4.0]])
    path = tmp_path / f"truth-{cache_key('env1', 'online', 7, 20)}.npz"
    np.savez_compressed(path, places=xy, strata=np.array(["road", "north"]), truth=[0.5, np.inf])

    def no_world(env: str, seed: int, condition: str = "online") -> None:
        raise AssertionError("a cached truth built a world")

    monkeypatch.setattr(truth_mod, "_probe_world", no_world)
    places, strata, felt = cached_truth("env1", 7, 20, ArteConfig(), tmp_path)
    assert np.array_equal(places, xy) and strata == ["road", "north"]
    assert felt[0] == 0.5 and np.isposinf(felt[1])


def test_unprobed_classes_take_the_median_of_the_probed() -> None:
    classes = np.array([[1, 2], [3, 3]], np.int32)
    t = OracleTruth(classes, np.array([1, 2], np.int32), np.array([0.2, 0.6]),
                    np.zeros((2, 1)), ("a/-", "b/-"))  # fmt: skip
    assert t.class_felt() == {1: 0.2, 2: 0.6, 3: pytest.approx(0.4)}
