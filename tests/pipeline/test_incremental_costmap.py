"""The loop's incremental costmap (issue 32) publishes the whole recompute's costmap."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from arte.learning import OfflineConfig
from arte.pipeline import Arte, ArteConfig, train_offline
from arte.supervision.generator import Sample
from tests.pipeline.stream import stream


def test_the_loop_publishes_the_whole_recompute_s_costmap() -> None:
    """Two loops on the same stream, one incremental, one recomputing every cell every cycle
    (the dense pass of before): the same costmap after every cycle, learning steps (fed
    samples) in some cycles and not in others, the map scrolling as the robot drives."""
    cfg = ArteConfig(
        method="eru", min_online_batch=5, replay_steps=0,
        offline=OfflineConfig(epochs=1, batch_size=10),
    )  # fmt: skip
    rng = np.random.default_rng(0)
    warm = [
        Sample(rng.uniform(0, 1, (3, 10, 10)).astype(np.float32), float(c), 0, 0, 0, 0, 1, 1)
        for c in rng.uniform(0, 2, 40)
    ]
    off = train_offline(warm, replace(cfg, method="off"))
    inc, full = Arte(cfg, off), Arte(cfg, off)
    full.incremental_costmap = False
    for k, cyc in enumerate(stream(3.0)):
        if k % 7 == 3:  # a learning step in this cycle
            for a in (inc, full):
                a.add_samples(warm[:5])
        for a in (inc, full):
            a.process(pose=cyc.poses, imu=cyc.imu, scan=cyc.scan)
        got, want = inc.costmap, full.costmap
        assert got is not None and want is not None
        np.testing.assert_allclose(got.cost, want.cost, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(got.uncertainty, want.uncertainty, rtol=1e-5, atol=1e-6)
        assert got.observed is not None and want.observed is not None
        np.testing.assert_allclose(got.observed, want.observed, rtol=1e-5, atol=1e-6)
        assert (got.lethal == want.lethal).all() and (got.unknown == want.unknown).all()
    assert inc.step_count == full.step_count > 0
    cache = inc._costmap_cache
    assert cache.full_passes > 0
