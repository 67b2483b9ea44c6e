"""How the loop uses the cores changes its timing only: the learning step on a second thread
and the costmap on two give the serial loop's results."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from arte.core import PointCloud, Pose
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield
from arte.pipeline import Arte, ArteConfig, configure_threads, train_offline
from tests.pipeline.stream import stream
from tests.pipeline.synthetic import BEFORE, TYPES, mixed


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


def test_costmap_threads_change_only_the_timing() -> None:
    """The costmap's dense pass on two threads gives the costmap of one thread, and the loop's
    own thread count is restored after it."""
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    terrain = DemoTerrain(0, size_m=30.0)
    pose = Pose.from_xyz_rpy(0.0, 0.0, float(terrain(np.array([0.0]), np.array([0.0]))[0]) + 0.6)
    scan = PointCloud(
        scan_heightfield(terrain, pose, LidarModel(), np.random.default_rng(1)), "world", 0.0
    )
    costs = []
    for threads in (1, 2):
        cfg = replace(ArteConfig(method="off"), costmap_threads=threads)
        configure_threads(cfg)
        arte = Arte(cfg, off)
        arte.process(pose=pose, scan=scan)
        assert torch.get_num_threads() == 1
        assert arte.costmap is not None
        costs.append(arte.costmap.cost)
    assert np.allclose(costs[0], costs[1], atol=1e-6)
    assert costs[0].std() > 0  # a real map, not a blank one


def test_parallel_learning_publishes_the_serial_loop_s_costmaps() -> None:
    """With scans: the step on its own thread overlaps the map and the costmap (priced by its
    own copy of the model), and every cycle's costmap and the weights equal the serial loop's."""
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    runs = []
    for parallel in (False, True):
        cfg = replace(ArteConfig(method="eru"), parallel_learning=parallel, min_online_batch=5)
        arte = Arte(cfg, off)
        rng = np.random.default_rng(4)
        costs = []
        for k, cyc in enumerate(stream(2.0)):
            if k % 5 == 1:
                arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
            arte.process(pose=cyc.poses, imu=cyc.imu, scan=cyc.scan)
            costs.append(None if arte.costmap is None else arte.costmap.cost.copy())
        assert arte.step_count > 5 and arte.reprices > 1
        runs.append((costs, arte.model.state_dict()))  # type: ignore[union-attr]
        arte.close()
    (c0, m0), (c1, m1) = runs
    assert sum(c is not None for c in c0) > 5
    for a, b in zip(c0, c1, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    assert all(torch.equal(m0[k], m1[k]) for k in m0)
