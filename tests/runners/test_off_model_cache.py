"""The Off model kept beside its sample set: trained once per set and settings, read back
equal after, trained again (and replaced) when the kept file is damaged, and kept apart for
other settings."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from arte.pipeline import ArteConfig
from arte.pipeline import offline as offline_mod
from arte.runners.samples import cache_path, cached_offline_model, off_model_path


def _set(root: Path, n: int = 80) -> Path:
    """A small offline set of env1 seed 0 in the cache's format (patches, costs, xy)."""
    rng = np.random.default_rng(0)
    patches = rng.random((n, 3, 10, 10)).astype(np.float32)
    costs = 1.0 + 3.0 * patches.mean(axis=(1, 2, 3)) + 0.1 * rng.random(n)
    xy = np.stack([0.25 * np.arange(n), np.zeros(n)], axis=1)
    path = cache_path(root, "env1", "offline", 0, 500)
    np.savez_compressed(path, patches=patches, costs=costs, xy=xy)
    return path


def test_the_off_model_is_trained_once_then_read_back_and_a_damaged_one_is_redone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    set_path = _set(tmp_path)
    cfg = ArteConfig(seed=0, offline=replace(ArteConfig().offline, epochs=2))
    trained: list[int] = []
    real = offline_mod.train_offline

    def counting(samples, config=None, progress=None):  # type: ignore[no-untyped-def]
        trained.append(len(samples))
        return real(samples, config, progress)

    monkeypatch.setattr(offline_mod, "train_offline", counting)
    first = cached_offline_model("env1", 0, cfg, cache_dir=tmp_path)
    kept = off_model_path(cfg, set_path)
    assert kept.is_file() and kept.parent == set_path.parent and trained == [80]
    again = cached_offline_model("env1", 0, replace(cfg, method="er"), cache_dir=tmp_path)
    assert trained == [80]  # read back: the method does not train the Off model
    assert again.bins.edges == first.bins.edges and again.losses == first.losses
    assert all(torch.equal(again.model_state[k], v) for k, v in first.model_state.items())

    # other settings, other samples: a model of their own
    assert off_model_path(replace(cfg, seed=1), set_path) != kept
    assert off_model_path(cfg, set_path, first=40) != kept
    other = replace(cfg, offline=replace(cfg.offline, epochs=3))
    assert off_model_path(other, set_path) != kept
    cached_offline_model("env1", 0, cfg, cache_dir=tmp_path, first=40)
    assert trained == [80, 40]

    kept.write_bytes(kept.read_bytes()[:100])  # cut short
    redone = cached_offline_model("env1", 0, cfg, cache_dir=tmp_path)
    assert trained == [80, 40, 80]
    assert all(torch.equal(redone.model_state[k], v) for k, v in first.model_state.items())
    assert cached_offline_model("env1", 0, cfg, cache_dir=tmp_path).losses == first.losses
    assert trained == [80, 40, 80]  # the replaced file reads back
