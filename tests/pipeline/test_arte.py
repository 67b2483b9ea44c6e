from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from arte.core import CheckpointError, ConfigError, InputError, PointCloud, Pose
from arte.pipeline import Arte, ArteConfig, train_offline
from tests.pipeline.synthetic import BEFORE, TYPES, mixed


@pytest.fixture(scope="module")
def offline():  # type: ignore[no-untyped-def]
    return train_offline(
        mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0)), ArteConfig(method="off")
    )


def test_methods_and_their_needs(offline) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="unknown method"):
        ArteConfig(method="sgd")
    with pytest.raises(ConfigError, match="needs the Off model"):
        Arte(ArteConfig(method="eru"))
    assert Arte(ArteConfig(method="mean")).learner is None
    assert Arte(ArteConfig(method="off"), offline).learner is None
    for m in ("ft", "er", "mir", "eru"):
        assert Arte(ArteConfig(method=m), offline).learner.name == m  # type: ignore[union-attr]


def _ground_scan(rng: np.random.Generator, with_body: bool) -> PointCloud:
    """Flat ground 0.6 m below the LiDAR, plus (optionally) returns from the robot's own body."""
    r = rng.uniform(1.0, 9.0, 20000)
    a = rng.uniform(-np.pi, np.pi, 20000)
    ground = np.stack([r * np.cos(a), r * np.sin(a), np.full_like(r, -0.6)], 1)
    pts = [ground]
    if with_body:  # the bumper, the wheels, a mast: inside the robot's box, above the ground
        pts.append(
            np.stack(
                [
                    rng.uniform(-0.5, 0.4, 3000),
                    rng.uniform(-0.3, 0.3, 3000),
                    rng.uniform(-0.5, 0.1, 3000),
                ],
                1,
            )
        )
    return PointCloud(np.concatenate(pts).astype(np.float32), "lidar", 0.0)


def test_returns_from_the_robot_itself_never_enter_the_map() -> None:
    rng = np.random.default_rng(1)
    arte = Arte(ArteConfig(method="mean"))
    base = Pose.from_xyz_rpy(0.0, 0.0, 0.165)
    arte.process(pose=base, scan=_ground_scan(rng, with_body=True))
    assert arte.self_points == 3000
    lay = arte.map.layers()  # type: ignore[union-attr]
    assert np.nanmax(lay.max_height) < 0.02  # nothing above the ground anywhere
    cm = arte.costmap
    assert cm is not None and not cm.lethal.any()


def test_scan_needs_a_pose_and_the_right_types() -> None:
    arte = Arte(ArteConfig(method="mean"))
    scan = _ground_scan(np.random.default_rng(0), with_body=False)
    with pytest.raises(InputError, match="needs an odometry pose"):
        arte.process(scan=scan)
    with pytest.raises(InputError, match="pose must be a Pose"):
        arte.process(pose=(0.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="Sample records"):
        arte.add_samples([1, 2])  # type: ignore[list-item]


def _feed(arte: Arte, seed: int, batches: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(batches):
        arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
        arte.process()


def test_resume_after_a_checkpoint_is_bit_identical(offline, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    cfg = ArteConfig(method="eru")
    a = Arte(cfg, offline)
    _feed(a, 1, 8)
    a.process(
        pose=Pose.from_xyz_rpy(0.0, 0.0, 0.165),
        scan=_ground_scan(np.random.default_rng(2), False),
        learn=False,
    )
    a.add_samples(mixed(["grass"], 3, BEFORE, np.random.default_rng(9)))  # pending at save
    path = a.save(tmp_path / "arte.pt", include_map=True)
    _feed(a, 3, 6)
    want = {k: v.clone() for k, v in a.model.state_dict().items()}  # type: ignore[union-attr]

    b = Arte(cfg, offline)
    b.load(path)
    assert b.pending_samples == 3 and b.map is not None
    assert np.array_equal(b.map.layers().elevation, a.map.layers().elevation, equal_nan=True)  # type: ignore[union-attr]
    _feed(b, 3, 6)
    got = b.model.state_dict()  # type: ignore[union-attr]
    assert all(torch.equal(want[k], got[k]) for k in want)
    assert b.learner.step_count == a.learner.step_count  # type: ignore[union-attr]


def test_bad_state_files_raise_and_change_nothing(offline, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    a = Arte(ArteConfig(method="er"), offline)
    _feed(a, 1, 3)
    good = a.save(tmp_path / "good.pt")
    before = {k: v.clone() for k, v in a.model.state_dict().items()}  # type: ignore[union-attr]
    truncated = tmp_path / "trunc.pt"
    truncated.write_bytes(good.read_bytes()[:200])
    other = tmp_path / "other.pt"
    torch.save({"hello": 1}, other)
    pickled = tmp_path / "pickled.pt"
    torch.save({"format": "arte.pipeline.state", "x": Path("/")}, pickled)
    eru_state = Arte(ArteConfig(method="eru"), offline).save(tmp_path / "eru.pt")
    for bad, match in (
        (truncated, "not a readable"),
        (other, "not an ARTE pipeline state"),
        (pickled, "not a readable"),
        (eru_state, "method 'eru'"),
        (tmp_path / "missing.pt", "no such"),
    ):
        with pytest.raises(CheckpointError, match=match):
            a.load(bad)
        after = a.model.state_dict()  # type: ignore[union-attr]
        assert all(torch.equal(before[k], after[k]) for k in before)


def test_histories_are_bounded_and_percentiles_cover_every_cycle(offline) -> None:  # type: ignore[no-untyped-def]
    class Small(Arte):
        STEPS_KEPT = 5
        TIMINGS_KEPT = 7

    arte = Small(ArteConfig(method="er"), offline)
    rng = np.random.default_rng(0)
    seen = []
    for _ in range(30):
        arte.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
        seen.append(arte.process().timings_ms["learning"])
    assert arte.step_count == 30 and len(arte.steps) == 5
    learning = arte.timings["learning"]
    assert learning.count == 30 and list(learning.recent) == seen[-7:]
    # the percentile covers all 30 steps, not only the 7 kept
    exact = float(np.percentile(seen, 95, method="inverted_cdf"))
    assert arte.stage_percentiles(95.0)["learning"] == pytest.approx(exact, rel=0.006)


def test_the_free_heap_is_released_every_trim_period(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import arte.pipeline.arte as mod

    calls = []
    monkeypatch.setattr(mod, "release_free_heap", lambda: calls.append(1) or True)

    class Small(Arte):
        HEAP_TRIM_EVERY = 4

    arte = Small(ArteConfig(method="mean"))
    for i in range(10):
        arte.process(pose=Pose((0.01 * i, 0.0, 0.0), stamp_s=0.1 * i))
    assert arte.cycles == 10 and arte.heap_trims == len(calls) == 2
    monkeypatch.undo()
    import arte.core.heap as heap

    assert mod.release_free_heap is heap.release_free_heap
    assert heap.release_free_heap() is (heap._MALLOC_TRIM is not None)  # glibc: trims; else no-op


def test_threads_are_set_only_when_asked(offline) -> None:  # type: ignore[no-untyped-def]
    from arte.pipeline import configure_threads

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        Arte(ArteConfig(method="er", torch_threads=1), offline)
        train_offline(mixed(list(TYPES), 2, BEFORE, np.random.default_rng(0)), ArteConfig())
        assert torch.get_num_threads() == 2  # no side effect of building or training
        configure_threads(ArteConfig(torch_threads=1))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_one_robot_geometry() -> None:
    from dataclasses import replace

    from arte.core import RobotGeometry

    geo = RobotGeometry(wheelbase_m=0.6)
    cfg = ArteConfig(method="mean", robot=geo)
    assert cfg.supervision.robot == geo and cfg.costmap.robot == geo
    arte = Arte(cfg)
    assert arte.robot == geo and arte.generator.config.robot == geo
    other = replace(cfg, robot=RobotGeometry(wheelbase_m=0.7))
    assert other.supervision.robot == other.robot == other.costmap.robot
    base = ArteConfig()
    with pytest.raises(ConfigError, match=r"set ArteConfig\.robot"):
        replace(base, supervision=replace(base.supervision, robot=geo))


def test_the_patch_is_one_setting_on_the_costmap() -> None:
    from arte.costmap import CostmapConfig
    from arte.mapping.config import GridMapConfig
    from arte.supervision.generator import SupervisionConfig

    cfg = ArteConfig(
        map=GridMapConfig(resolution_m=0.1), costmap=CostmapConfig(patch_m=0.4, stride_m=0.2)
    )
    assert cfg.supervision.patch_m == 0.4 and cfg.patch_cells == 4  # the generator cuts it
    # the old way, both set and equal, still reads (settings files that set both)
    both = ArteConfig(
        supervision=SupervisionConfig(patch_m=0.4), costmap=CostmapConfig(patch_m=0.4)
    )
    assert both.supervision.patch_m == both.costmap.patch_m == 0.4
    with pytest.raises(ConfigError, match=r"set ArteConfig\.costmap\.patch_m"):
        ArteConfig(supervision=SupervisionConfig(patch_m=0.4))
    default = ArteConfig()
    assert default.supervision.patch_m == default.costmap.patch_m == 0.5
    assert default.supervision == SupervisionConfig()  # the sample-set cache keys on its repr


def test_predict_cost_is_the_mean_rule_or_the_models_expected_cost(offline) -> None:  # type: ignore[no-untyped-def]
    from arte.pipeline.offline import class_probabilities, make_model, predict_cost

    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, (4, 3, 10, 10)).astype(np.float32)
    assert np.allclose(predict_cost(None, None, p), p.mean(axis=(1, 2, 3)))
    arte = Arte(ArteConfig(method="off"), offline)
    model = arte.model
    assert model is not None and not model.training
    model.train()  # its mode comes back as it was
    probs = class_probabilities(model, p)
    assert probs.shape == (4, 10) and model.training
    assert np.allclose(arte.predict_cost(p), offline.bins.level(probs))
    assert not np.allclose(offline.bins.level(probs), offline.bins.level(probs, "expected"))
    with pytest.raises(InputError, match="bins"):
        predict_cost(make_model(ArteConfig()), None, p)
    with pytest.raises(InputError, match="shape"):
        predict_cost(None, None, p[0])


def test_check_state_decodes_a_fitting_state_and_changes_nothing(offline) -> None:  # type: ignore[no-untyped-def]
    from arte.pipeline.state import check_state

    a = Arte(ArteConfig(method="er"), offline)
    _feed(a, 1, 2)
    state = a.state_dict(include_map=True)
    got = check_state(state, a.config, a.learner, a.model)
    assert got.samples_seen == a.samples_seen and got.scans == a.scans
    assert len(got.pending) == a.pending_samples and got.bins == a.bins
    assert got.map is None and a.map is None  # no scan yet: no map to rebuild
    with pytest.raises(CheckpointError, match="method 'er'"):
        check_state(state, ArteConfig(method="eru"), None, None)
    with pytest.raises(CheckpointError, match="mapping"):
        check_state([1, 2], a.config, a.learner, a.model)


def test_pending_samples_keep_their_far_views_through_a_state(offline, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from arte.pipeline.offline import samples_to_tensors
    from arte.pipeline.state import check_state
    from arte.supervision import View

    rng = np.random.default_rng(4)
    base = mixed(["gravel"], 3, BEFORE, rng)
    views = [
        View(rng.uniform(0, 1, s.patch.shape).astype(np.float32), 0.6 + 0.1 * k, 3.5 + k)
        for k, s in enumerate(base)
    ]
    samples = [
        base[0]._replace(views=(views[0], views[1])),
        base[1],
        base[2]._replace(views=(views[2],)),
    ]
    a = Arte(ArteConfig(method="er"), offline)
    a.add_samples(samples)
    got = check_state(a.state_dict(), a.config, a.learner, a.model).pending
    assert [len(s.views) for s in got] == [2, 0, 1]
    assert np.array_equal(got[0].views[1].patch, views[1].patch)
    assert got[2].views[0].range_m == pytest.approx(views[2].range_m)
    # the learner sees every view as an example of its sample's class
    x, y = samples_to_tensors(samples, offline.bins)
    assert x.shape[0] == 3 + 3 and y[3] == y[0] and y[4] == y[0] and y[5] == y[2]
    assert samples_to_tensors(samples, offline.bins, views=False)[0].shape[0] == 3
    # a state whose view belongs to no sample is refused
    bad = a.state_dict()
    bad["pending"]["view_meta"][0, 0] = 7.0
    with pytest.raises(CheckpointError, match="view 0"):
        check_state(bad, a.config, a.learner, a.model)


def test_replay_steps_train_on_the_memory_one_step_a_cycle_and_resume_exactly(  # type: ignore[no-untyped-def]
    offline, tmp_path: Path
) -> None:
    cfg = ArteConfig(method="eru", replay_steps=3, replay_batch=6)
    a = Arte(cfg, offline)
    rng = np.random.default_rng(5)
    a.add_samples(mixed(["gravel", "rocks"], 5, BEFORE, rng))
    first = a.process()
    assert first.step is not None and a.learner.step_count == 1  # type: ignore[union-attr]
    before = {k: v.clone() for k, v in a.model.state_dict().items()}  # type: ignore[union-attr]
    rehearsed = a.process()
    assert rehearsed.step is not None and rehearsed.step.n_new == 6 and a.replays == 1
    assert a.learner.step_count == 1  # type: ignore[union-attr]  # no new batch was learned
    assert a.learner.memory.n_seen == 10  # type: ignore[union-attr]  # nor offered again
    assert any(not torch.equal(before[k], v) for k, v in a.model.state_dict().items())  # type: ignore[union-attr]
    path = a.save(tmp_path / "mid.pt")  # two rehearsals left
    steps = [a.process().step is not None for _ in range(4)]
    assert steps == [True, True, False, False] and a.replays == 3 and a.step_count == 4
    want = {k: v.clone() for k, v in a.model.state_dict().items()}  # type: ignore[union-attr]
    b = Arte(cfg, offline)
    b.load(path)
    for _ in range(4):
        b.process()
    got = b.model.state_dict()  # type: ignore[union-attr]
    assert all(torch.equal(want[k], got[k]) for k in want)
    # a new batch starts the count again; an empty memory has nothing to rehearse
    c = Arte(cfg, offline)
    c.add_samples(mixed(["gravel"], 10, BEFORE, rng))
    c.process()
    c.add_samples(mixed(["rocks"], 10, BEFORE, rng))
    c.process()
    assert c.learner.step_count == 2 and c.replays == 0  # type: ignore[union-attr]
    with pytest.raises(ConfigError, match="replay_steps"):
        ArteConfig(replay_steps=-1)
    bad = a.state_dict()
    bad["replay"] = {"left": "2"}
    with pytest.raises(CheckpointError, match="replay"):
        Arte(cfg, offline).load_state_dict(bad)
