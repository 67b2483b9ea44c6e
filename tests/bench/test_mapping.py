from __future__ import annotations

import numpy as np
import pytest

from arte.bench.mapping import LeanReference, bincount_reference, run
from arte.mapping import GridMap, GridMapConfig


def _cloud(rng: np.random.Generator, n: int, half: float) -> np.ndarray:
    pts = rng.uniform(-half, half, (n, 3)).astype(np.float32)
    pts[:, 2] = rng.normal(0.0, 2.0, n)
    bad = rng.integers(0, n, n // 50)
    pts[bad, rng.integers(0, 3, len(bad))] = rng.choice([np.nan, np.inf, -np.inf], len(bad))
    return pts


def test_the_lean_reference_computes_the_maps_moments() -> None:
    """On an empty map the lean reference's moments are the map's to the bit, with points
    dropped for every reason (non-finite, outside, out of the band), its buffers reused across
    clouds of other sizes; the float64 reference agrees within rounding where no point is
    out of the band."""
    cfg = GridMapConfig(size_m=6.0)
    rng = np.random.default_rng(3)
    lean = LeanReference(0.0, -cfg.z_below_robot_m, cfg.z_above_robot_m)
    for n in (40_000, 5_000, 40_000):
        pts = _cloud(rng, n, 4.0)
        gmap = GridMap(cfg)
        gmap.insert(pts)
        assert gmap.stats.out_of_band > 0 and gmap.stats.outside > 0 and gmap.stats.nonfinite > 0
        ours = gmap.state_dict()["acc"]
        assert np.array_equal(lean(pts, gmap.spec), np.asarray(ours).reshape(-1, 10).T)
    pts[:, 2] = np.clip(pts[:, 2], -3.0, 3.0)
    gmap = GridMap(cfg)
    gmap.insert(pts)
    np.testing.assert_allclose(
        bincount_reference(pts, gmap.spec), lean(pts, gmap.spec), rtol=1e-9, atol=1e-12
    )


def test_bench_mapping_reports_both_ratios(monkeypatch: pytest.MonkeyPatch) -> None:
    import arte.bench.mapping as bench

    def scan(terrain, pose, lidar, rng):  # type: ignore[no-untyped-def]
        """A cheap stand-in for the ray-marched scan (most of the bench's set-up time)."""
        return _cloud(rng, 8000, 3.0)

    monkeypatch.setattr(bench, "scan_heightfield", scan)
    res = run(points=40_000, runs=2)
    d = res.to_dict()
    assert d["ratio"] == d["points_per_s"] / d["reference_points_per_s"]
    assert d["lean_ratio"] == d["points_per_s"] / d["lean_reference_points_per_s"]
    assert d["origin_lean_ratio"] == d["origin_points_per_s"] / d["lean_reference_points_per_s"]
    assert d["origin_rays"] == 10_000  # every 4th of 40,000 returns, all inside the map
    assert all(float(d[k]) > 0 for k in d)
    assert any("lean" in measure for measure, _ in res.rows())
