"""The loop's incremental costmap (issue 32) publishes the whole recompute's costmap."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from arte.costmap.build import model_costmap
from arte.learning import OfflineConfig
from arte.pipeline import Arte, ArteConfig, train_offline
from arte.supervision.generator import Sample
from tests.pipeline.stream import stream


def _eru_config(replay_steps: int) -> ArteConfig:
    """ERU, a step once 5 samples wait, a one-epoch Off model."""
    return ArteConfig(
        method="eru", min_online_batch=5, replay_steps=replay_steps,
        offline=OfflineConfig(epochs=1, batch_size=10),
    )  # fmt: skip


def _warm(seed: int) -> list[Sample]:
    """40 random samples (patches and costs) for the Off model and the learning steps."""
    rng = np.random.default_rng(seed)
    return [
        Sample(rng.uniform(0, 1, (3, 10, 10)).astype(np.float32), float(c), 0, 0, 0, 0, 1, 1)
        for c in rng.uniform(0, 2, 40)
    ]


def test_the_loop_publishes_the_whole_recompute_s_costmap() -> None:
    """Two loops on the same stream, one incremental, one recomputing every cell every cycle
    (the dense pass of before): the same costmap after every cycle, learning steps (fed
    samples) in some cycles and not in others, the map scrolling as the robot drives."""
    cfg, warm = _eru_config(replay_steps=0), _warm(0)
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


def test_the_costmap_is_priced_by_the_weights_of_the_last_step_before_the_cycle() -> None:
    """The costmap is priced by the model's copy, brought up to the learner's after each step:
    every cell of a cycle's costmap (the scan's new cells too) is priced by the weights the
    previous cycles' steps left, never by the step of the same cycle nor a mix."""
    cfg, warm = _eru_config(replay_steps=3), _warm(1)
    a = Arte(cfg, train_offline(warm, replace(cfg, method="off")))
    assert a.model is not None
    priced = copy.deepcopy(a.model)
    stale = 0
    for k, cyc in enumerate(stream(3.0)):
        if k in (2, 14):
            a.add_samples(warm[:5])
        a.process(pose=cyc.poses, imu=cyc.imu, scan=cyc.scan)
        if a.costmap is not None and a._cn is not None:
            assert a.map is not None and a._known is not None and a._lethal is not None
            args = (a._cn, a._known, a._lethal, a.map.spec, cfg.costmap)
            want = model_costmap(priced, *args)
            np.testing.assert_allclose(a.costmap.cost, want.cost, rtol=1e-5, atol=1e-6)
            live = model_costmap(a.model, *args)
            stale += int(np.abs(live.cost - want.cost).max() > 1e-5)
        priced = copy.deepcopy(a.model)  # this cycle's step prices the next cycle
    assert a.step_count == a.reprices == 2 * (1 + 3)
    assert stale > 0  # a cycle with a step was priced by the weights before it
