"""The sample-set cache keeps the far views of every sample (issue 29)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arte.runners.samples import SampleSet, load_set


def _set(rng: np.random.Generator) -> SampleSet:
    b, r, n = 5, 3, 10
    known = np.zeros((b, r), np.float32)
    known[0, :2] = (0.7, 0.55)
    known[3, 0] = 0.9
    rng_range = np.where(known > 0, rng.uniform(3, 8, (b, r)), np.nan).astype(np.float32)
    return SampleSet(
        "env1", "online", 3,
        rng.uniform(0, 1, (b, 3, n, n)).astype(np.float32), rng.uniform(1, 5, b),
        rng.uniform(-5, 5, (b, 2)), rng.uniform(0, 1, (b, r, 3, n, n)).astype(np.float32),
        known, rng_range,
    )  # fmt: skip


def test_views_round_trip_through_samples_and_the_cache_file(tmp_path: Path) -> None:
    s = _set(np.random.default_rng(0))
    samples = s.to_samples()
    assert [len(x.views) for x in samples] == [2, 0, 0, 1, 0]
    assert np.array_equal(samples[3].views[0].patch, s.view_patches[3, 0])  # type: ignore[index]
    vp, owner, vr = s.views()
    assert owner.tolist() == [0, 0, 3] and vp.shape == (3, 3, 10, 10)
    assert np.allclose(vr, [s.view_range[0, 0], s.view_range[0, 1], s.view_range[3, 0]])  # type: ignore[index]
    first = s.first(2)
    assert first.costs.shape == (2,) and first.view_known.shape == (2, 3)  # type: ignore[union-attr]
    path = tmp_path / "set.npz"
    np.savez_compressed(
        path, patches=s.patches, costs=s.costs, xy=s.xy, view_patches=s.view_patches,
        view_known=s.view_known, view_range=s.view_range,
    )  # fmt: skip
    back = load_set(path, "env1", "online", 3)
    assert [len(x.views) for x in back.to_samples()] == [2, 0, 0, 1, 0]


def test_a_set_without_views_reads_with_none(tmp_path: Path) -> None:
    s = _set(np.random.default_rng(1))
    path = tmp_path / "old.npz"
    np.savez_compressed(path, patches=s.patches, costs=s.costs, xy=s.xy)
    back = load_set(path, "env1", "online", 3)
    assert back.view_patches is None and all(x.views == () for x in back.to_samples())
    assert back.views()[0].shape == (0, 3, 10, 10)
