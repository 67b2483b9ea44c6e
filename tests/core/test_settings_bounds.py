"""Every config refuses NaN, inf, negative, zero and huge values where they make no sense, with
a ConfigError naming the field; sizes that allocate are refused with the memory they would
need, before anything is allocated (issue 20, item 7)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arte.core.errors import ConfigError
from arte.core.limits import MAX_MEMORY_BYTES, MAX_SEED, format_bytes
from arte.core.robot import RobotGeometry
from arte.core.settings import from_mapping
from arte.costmap.build import CostmapConfig
from arte.learning.config import OCLConfig, OfflineConfig
from arte.learning.learners import make_learner
from arte.learning.memory import ReservoirMemory
from arte.mapping.config import GRID_BYTES_PER_CELL, GridMapConfig
from arte.mapping.gridmap import GridMap
from arte.metrics.pmi import PMIConfig
from arte.pipeline import ArteConfig
from arte.planning.field import PlannerConfig
from arte.planning.global_map import GlobalMapConfig
from arte.planning.mppi import MPPIConfig
from arte.planning.navigator import LoopConfig, RecoveryConfig
from arte.ros.node import NodeSettings
from arte.runners.episode import NavigateConfig
from arte.sim.config import ImuConfig, LidarConfig, OdomConfig, SimConfig, SimRobot
from arte.sim.probe import ProbeConfig

NAN, INF = math.nan, math.inf

CONFIGS = [
    RobotGeometry, GridMapConfig, CostmapConfig, OCLConfig, OfflineConfig, ArteConfig,
    PlannerConfig, GlobalMapConfig, MPPIConfig, PMIConfig, SimRobot, LidarConfig, ImuConfig,
    OdomConfig, SimConfig, ProbeConfig, NodeSettings, NavigateConfig, RecoveryConfig,
    LoopConfig,
]  # fmt: skip

# (config, field, bad value): each must be refused with the field's name in the message
BAD: list[tuple[type, str, Any]] = [
    # the probe's findings
    (GridMapConfig, "size_m", 1.0e6),
    (RobotGeometry, "lidar_xyz_m", (0.1, NAN, 0.45)),
    (RobotGeometry, "lidar_xyz_m", (0.1, 0.0, INF)),
    (RobotGeometry, "lidar_xyz_m", (0.1, 0.0, 1e3)),
    (ArteConfig, "self_filter_margin_m", -0.1),
    (ArteConfig, "self_filter_margin_m", NAN),
    (ArteConfig, "torch_threads", 10**6),
    (ArteConfig, "map_threads", 10**6),
    (ArteConfig, "costmap_threads", 0),
    (ArteConfig, "cores", -1),
    (ArteConfig, "cores", 257),
    (ArteConfig, "model_width", 0),
    (ArteConfig, "model_width", 10**6),
    (ArteConfig, "seed", 2**70),
    (ArteConfig, "seed", -1),
    (ArteConfig, "num_classes", 10**6),
    (ArteConfig, "max_online_batch", 10**6),
    (ArteConfig, "max_pose_jump_m", 1e9),
    (ArteConfig, "max_clock_jump_s", INF),
    (ArteConfig, "max_speed_mps", 1e4),
    # the map
    (GridMapConfig, "size_m", NAN),
    (GridMapConfig, "size_m", INF),
    (GridMapConfig, "size_m", -20.0),
    (GridMapConfig, "resolution_m", 0.0),
    (GridMapConfig, "resolution_m", 1e-7),
    (GridMapConfig, "ground_radius_m", 1e5),
    (GridMapConfig, "z_below_robot_m", 1e9),
    (GridMapConfig, "slope_max_rad", 4.0),
    (GridMapConfig, "solid_max_slope_rad", NAN),
    (GridMapConfig, "min_points_slope", 10**9),
    (GridMapConfig, "solid_min_points", 0),
    # the robot
    (RobotGeometry, "height_m", 0.0),
    (RobotGeometry, "height_m", NAN),
    (RobotGeometry, "base_height_m", -1.0),
    (RobotGeometry, "length_m", 1e3),
    (RobotGeometry, "max_yaw_rate_radps", 0.0),
    (RobotGeometry, "max_speed_mps", INF),
    # the costmap
    (CostmapConfig, "patch_m", 1e4),
    (CostmapConfig, "min_known_fraction", NAN),
    (CostmapConfig, "headings_rad", tuple(float(i) for i in range(100))),
    # the learners
    (OCLConfig, "memory_capacity", -1),
    (OCLConfig, "memory_capacity", 10**9),
    (OCLConfig, "memory_batch", 10**7),
    (OCLConfig, "max_batch", 10**9),
    (OCLConfig, "lr", INF),
    (OCLConfig, "eru_tau", 0.0),
    (OCLConfig, "label_sigma", -1.0),
    (OCLConfig, "label_sigma", INF),
    (OfflineConfig, "label_sigma", 1e4),
    (OfflineConfig, "epochs", 10**9),
    (OfflineConfig, "batch_size", 0),
    (OfflineConfig, "weight_decay", INF),
    (OfflineConfig, "momentum", NAN),
    # planning
    (PlannerConfig, "steer_m", 1e9),
    (PlannerConfig, "robot_bias", NAN),
    (PlannerConfig, "weight", INF),
    (PlannerConfig, "inscribed_radius_m", NAN),
    (PlannerConfig, "inflation_radius_m", 1e9),
    (PlannerConfig, "cost_scaling_per_m", -1.0),
    (PlannerConfig, "unknown_quantile", 2.0),
    (PlannerConfig, "unknown_floor", NAN),
    (PlannerConfig, "boundary_xy", ((0.0, 0.0), (1.0, 1.0))),
    (RecoveryConfig, "max_actions", -1),
    (RecoveryConfig, "backup_speed_mps", INF),
    (RecoveryConfig, "grid_hold_s", NAN),
    (GlobalMapConfig, "size_m", 1e5),
    (GlobalMapConfig, "resolution_m", NAN),
    (MPPIConfig, "samples", 10**9),
    (MPPIConfig, "horizon", 0),
    (MPPIConfig, "threads", 10**6),
    (MPPIConfig, "threads", 0),
    (MPPIConfig, "dt_s", 1e3),
    (MPPIConfig, "max_speed_mps", NAN),
    (MPPIConfig, "min_speed_mps", -INF),
    (PMIConfig, "smooth_window_s", 1e9),
    (PMIConfig, "w_a", INF),
    # the simulator
    (SimRobot, "lidar_mount_m", (0.1, NAN, 0.55)),
    (SimRobot, "imu_mount_m", (0.0, 0.0, 1e6)),
    (SimRobot, "chassis_mass_kg", 1e9),
    (SimRobot, "ground_clearance_m", NAN),
    (LidarConfig, "beams", 10**6),
    (LidarConfig, "azimuths", 0),
    (LidarConfig, "max_range_m", 1e7),
    (LidarConfig, "min_range_m", 31.0),
    (LidarConfig, "min_elevation_deg", NAN),
    (ImuConfig, "rate_hz", 1e9),
    (ImuConfig, "accel_noise_std", INF),
    (OdomConfig, "scale_error", -1.0),
    (OdomConfig, "rate_hz", NAN),
    (SimConfig, "max_time_s", 1e12),
    (SimConfig, "goal_radius_m", 1e6),
    (ProbeConfig, "speed_mps", 1e4),
    (ProbeConfig, "run_up_m", 1e9),
    # the node and the closed loop
    (NodeSettings, "publish_period_s", INF),
    (NodeSettings, "stale_after_s", NAN),
    (NodeSettings, "scan_queue", 10**6),
    (NodeSettings, "message_queue", 10**9),
    (LoopConfig, "initial_samples", 10**9),
    (LoopConfig, "samples_per_replan", -1),
    (LoopConfig, "replan_period_s", INF),
    (LoopConfig, "track_period_s", 0.0),
    (NavigateConfig, "max_time_s", INF),
    (NavigateConfig, "settle_s", NAN),
    (NavigateConfig, "boundary_margin_m", -1.0),
    (NavigateConfig, "boundary_xy", ((0.0, 0.0), (1.0, 0.0), (NAN, 1.0))),
]


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_the_defaults_construct(cls):
    cls()


def test_the_project_s_named_presets_construct():
    OdomConfig.wheel()
    OdomConfig.exact()
    ArteConfig(method="ft", ocl=OCLConfig(memory_capacity=0))  # FT keeps no memory
    ArteConfig(map=GridMapConfig(size_m=40.0))


@pytest.mark.parametrize(
    ("cls", "name", "value"), BAD, ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in BAD]
)
def test_a_bad_value_is_refused_naming_its_field(cls, name, value):
    with pytest.raises(ConfigError) as err:
        dataclasses.replace(cls(), **{name: value})
    assert name in str(err.value), str(err.value)


@pytest.mark.parametrize(
    ("cls", "name", "value"), BAD, ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in BAD]
)
def test_the_same_value_from_a_settings_mapping_is_one_config_error(cls, name, value):
    """The CLI path: `from_mapping` with plain values (tuples as lists)."""
    plain = list(value) if isinstance(value, tuple) else value
    with pytest.raises(ConfigError, match=name.split(".")[0]):
        from_mapping(cls, {name: plain})


@pytest.mark.parametrize(
    ("cls", "kwargs", "what"),
    [
        (GridMapConfig, {"size_m": 1e6}, "grid map layers"),
        (GridMapConfig, {"size_m": 300.0}, "grid map layers"),
        (GridMapConfig, {"resolution_m": 1e-4}, "grid map layers"),
        (GlobalMapConfig, {"size_m": 1500.0}, "global costmap"),
        (MPPIConfig, {"samples": 10**6, "horizon": 10**4}, "rollouts"),
    ],
)
def test_a_huge_size_is_refused_with_the_memory_it_would_need(cls, kwargs, what):
    with pytest.raises(ConfigError) as err:
        cls(**kwargs)
    msg = str(err.value)
    field = next(iter(kwargs))
    assert f"{cls.__name__}.size_m" in msg or f"{cls.__name__}.{field}" in msg
    assert "would need" in msg and what in msg and "at most 4 GiB" in msg
    assert "\n" not in msg


def test_the_grid_map_figure_is_the_one_the_issue_asked_for():
    with pytest.raises(ConfigError) as err:
        GridMapConfig(size_m=1e6)
    msg = str(err.value)
    need = (1e6 / 0.05) ** 2 * GRID_BYTES_PER_CELL
    assert format_bytes(need) in msg and "PiB" in msg
    # what fits is said: the largest map at this resolution
    most = math.isqrt(MAX_MEMORY_BYTES // GRID_BYTES_PER_CELL) * 0.05
    assert f"max {most:.4g} m at 0.05 m" in msg
    GridMapConfig(size_m=most)  # and it does fit
    with pytest.raises(ConfigError, match="would need"):
        GridMapConfig(size_m=most + 1.0)


def test_the_grid_map_estimate_covers_what_a_map_allocates():
    cfg = GridMapConfig(size_m=2.0, resolution_m=0.05)  # 40 x 40 cells
    gmap = GridMap(cfg)
    arrays = [v for v in vars(gmap).values() if isinstance(v, np.ndarray)]
    arrays += list(gmap._store.values())
    layers = gmap.layers()
    arrays += [getattr(layers, f.name) for f in dataclasses.fields(layers) if f.name != "spec"]
    per_cell = sum(a.nbytes for a in arrays if a.size >= cfg.cells**2) / cfg.cells**2
    assert 0.9 * GRID_BYTES_PER_CELL <= per_cell <= GRID_BYTES_PER_CELL * 1.01
    assert cfg.estimated_bytes == pytest.approx(cfg.cells**2 * GRID_BYTES_PER_CELL)


def test_a_memory_that_replays_needs_a_slot_and_fits_in_memory():
    with pytest.raises(ConfigError, match="memory_capacity=0: method 'er'"):
        ArteConfig(method="er", ocl=OCLConfig(memory_capacity=0))
    with pytest.raises(ConfigError, match=r"ocl.memory_capacity=9000000 would need .*GiB"):
        ArteConfig(ocl=OCLConfig(memory_capacity=9_000_000))
    ArteConfig(ocl=OCLConfig(memory_capacity=1_000_000))  # 1.2 GiB of 10 x 10 patches: fits
    import torch

    model = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(4, 2))
    with pytest.raises(ConfigError, match="memory_capacity=0: ER replays"):
        make_learner("er", model, (4,), 2, OCLConfig(memory_capacity=0))
    make_learner("ft", model, (4,), 2, OCLConfig(memory_capacity=0))  # FT never had one
    with pytest.raises(ConfigError, match=r"ReservoirMemory.capacity=10000000 would need 1.09 TiB"):
        ReservoirMemory(10_000_000, (3, 100, 100))  # refused before torch allocates it


def test_seeds_up_to_2_63_construct_and_seed_torch_and_numpy():
    import torch

    cfg = ArteConfig(seed=MAX_SEED)
    torch.Generator().manual_seed(cfg.seed)
    np.random.default_rng(cfg.seed)
    with pytest.raises(ConfigError, match="seed"):
        ArteConfig(seed=MAX_SEED + 1)
    with pytest.raises(ConfigError, match="seed"):
        ArteConfig(seed=True)  # type: ignore[arg-type]


@settings(max_examples=60, deadline=None)
@given(size=st.floats(0.15, 10_000.0), res=st.sampled_from([0.02, 0.05, 0.1, 0.25]))
def test_a_map_constructs_iff_its_layers_fit(size, res):
    fits = (size / res) ** 2 * GRID_BYTES_PER_CELL <= MAX_MEMORY_BYTES and size / res >= 3
    if fits:
        cfg = GridMapConfig(size_m=size, resolution_m=res)
        assert cfg.estimated_bytes <= MAX_MEMORY_BYTES
    else:
        with pytest.raises(ConfigError, match="size_m"):
            GridMapConfig(size_m=size, resolution_m=res)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(-(2**70), 2**70), name=st.sampled_from(["torch_threads", "map_threads"]))
def test_a_thread_count_is_accepted_iff_in_1_to_256(n, name):
    if 1 <= n <= 256:
        assert getattr(ArteConfig(**{name: n}), name) == n
    else:
        with pytest.raises(ConfigError, match=name):
            ArteConfig(**{name: n})


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(allow_nan=True, allow_infinity=True),
    name=st.sampled_from(["self_filter_margin_m", "max_speed_mps", "max_pose_jump_m"]),
)
def test_a_float_setting_is_finite_and_in_range_or_refused(v, name):
    try:
        cfg = ArteConfig(**{name: v})
    except ConfigError as exc:
        assert name in str(exc)
        return
    assert math.isfinite(getattr(cfg, name)) and 0 <= getattr(cfg, name) <= 10_000


def test_the_node_s_navigator_settings_have_one_home_and_dump_without_none():
    """`plan/navigator/...` is the navigator's `LoopConfig`, as the episode's
    `NavigateConfig.navigator` is; the resolved settings the node puts on the parameter server
    hold no None (XML-RPC has none) and read back to the same settings."""
    from arte.ros.node import NodeSettings, settings_dump

    s = from_mapping(NodeSettings, {"plan": {"navigator": {"replan_period_s": 0.4}}})
    assert isinstance(s.plan.navigator, LoopConfig)
    assert s.plan.navigator.replan_period_s == 0.4
    assert NavigateConfig().navigator == LoopConfig()  # the same defaults, declared once
    dump = settings_dump(s)

    def nones(v):
        if isinstance(v, dict):
            return sum(nones(x) for x in v.values())
        if isinstance(v, list):
            return sum(nones(x) for x in v)
        return int(v is None)

    assert nones(dump) == 0
    assert from_mapping(NodeSettings, dump) == s
    with pytest.raises(ConfigError, match="replan_period_s"):
        from_mapping(NodeSettings, {"plan": {"navigator": {"replan_period_s": -1.0}}})
