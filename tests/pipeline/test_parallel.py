"""How the loop uses the cores changes its timing only: the helper thread (the learning step,
the ray walk, the plane fit and the mask beside the main thread's work) and the costmap on two
threads give the one-core loop's results."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from arte.core import PointCloud, Pose
from arte.core.threads import LOOPS_ENV, loop_cores, machine_cores, sharing_cores
from arte.mapping.synthetic import DemoTerrain, LidarModel, scan_heightfield
from arte.pipeline import Arte, ArteConfig, configure_threads, train_offline
from tests.pipeline.stream import Cycle, stream
from tests.pipeline.synthetic import BEFORE, TYPES, mixed


def test_parallel_learning_is_identical_to_serial() -> None:
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    models = []
    for parallel in (False, True):
        arte = Arte(replace(ArteConfig(method="eru"), cores=1, parallel_learning=parallel), off)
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


def _from_the_lidar(arte: Arte, cyc: Cycle) -> PointCloud:
    """The cycle's scan in the LiDAR's frame at its stamp (the last pose), so the loop places
    it with its origin and walks its rays."""
    lidar = cyc.poses[-1].compose(arte.robot.lidar_extrinsic)
    local = lidar.inverse().transform_points(cyc.scan.points).astype(np.float32)
    return PointCloud(local, "lidar", cyc.scan.stamp_s)


@pytest.mark.parametrize(
    "over",
    [
        {"cores": 2},
        {"cores": 2, "parallel_learning": False},
        {"cores": 1, "parallel_learning": True},
    ],
)
def test_two_cores_publish_the_one_core_loop_s_costmaps(over: dict[str, object]) -> None:
    """With scans: the helper thread takes the step beside the costmap (priced by its own copy
    of the model), the ray walk, the plane fit and the mask beside the map's other kernels, and
    every cycle's costmap and the weights equal the one-core loop's, to the bit."""
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    runs = []
    for setting in ({"cores": 1}, over):
        cfg = replace(ArteConfig(method="eru"), min_online_batch=5, **setting)  # type: ignore[arg-type]
        arte = Arte(cfg, off)
        assert arte.cores == setting["cores"]
        assert arte.parallel_learning == setting.get("parallel_learning", arte.cores >= 2)
        rng = np.random.default_rng(4)
        costs = []
        for k, cyc in enumerate(stream(2.0)):
            if k % 5 == 1:
                arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
            arte.process(pose=cyc.poses, imu=cyc.imu, scan=_from_the_lidar(arte, cyc))
            costs.append(None if arte.costmap is None else arte.costmap.cost.copy())
        assert arte.step_count > 5 and arte.reprices > 1
        assert arte.map is not None and arte.map.rays_walked > 0
        runs.append((costs, arte.model.state_dict(), arte.map.state_dict()))  # type: ignore[union-attr]
        arte.close()
        assert arte.map.helper is None and not arte.parallel_learning
        arte.process(pose=cyc.poses, imu=cyc.imu, scan=cyc.scan)  # on one thread after close
    (c0, m0, g0), (c1, m1, g1) = runs
    assert sum(c is not None for c in c0) > 5
    for a, b in zip(c0, c1, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    assert all(torch.equal(m0[k], m1[k]) for k in m0)
    np.testing.assert_array_equal(g0["evidence"], g1["evidence"])  # type: ignore[arg-type]


def test_the_default_loop_takes_its_share_of_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    off = train_offline(mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig())
    monkeypatch.delenv(LOOPS_ENV, raising=False)
    arte = Arte(ArteConfig(method="eru"), off)
    assert arte.cores == loop_cores() == machine_cores()
    arte.close()
    with sharing_cores(machine_cores()):  # as many loops as cores: one each
        arte = Arte(ArteConfig(method="eru"), off)
        assert arte.cores == 1 and not arte.parallel_learning and arte._executor is None
    mean = Arte(ArteConfig(method="mean", cores=1, parallel_learning=True))
    assert not mean.parallel_learning  # nothing learns
