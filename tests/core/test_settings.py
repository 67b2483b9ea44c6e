"""Config dataclasses from and to plain mappings (YAML files, ROS parameters)."""

from __future__ import annotations

import pytest
import yaml

from arte.core.errors import ConfigError
from arte.core.settings import from_mapping, merge, to_mapping
from arte.pipeline.config import ArteConfig


def test_partial_nested_mapping_keeps_the_other_defaults() -> None:
    cfg = from_mapping(
        ArteConfig,
        {"method": "er", "ocl": {"memory_capacity": 200}, "robot": {"lidar_xyz_m": [0.2, 0, 0.5]}},
    )
    default = ArteConfig()
    assert cfg.method == "er"
    assert cfg.ocl.memory_capacity == 200
    assert cfg.ocl.lr == default.ocl.lr  # ArteConfig's own default (0.1), not OCLConfig's
    assert cfg.robot.lidar_xyz_m == (0.2, 0.0, 0.5)
    # the robot is propagated to the components by ArteConfig itself
    assert cfg.costmap.robot == cfg.robot


def test_round_trip_through_yaml() -> None:
    cfg = from_mapping(ArteConfig, {"method": "mir", "costmap": {"stride_m": 0.5}})
    text = yaml.safe_dump(to_mapping(cfg))
    again = from_mapping(ArteConfig, yaml.safe_load(text))
    assert again == cfg


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"methd": "er"}, r"unknown setting\(s\) \['methd'\]"),
        ({"ocl": {"lr": "fast"}}, r"ArteConfig.ocl.lr: expected a number"),
        ({"num_classes": 2.5}, r"num_classes: expected an integer"),
        ({"parallel_learning": "yes"}, r"expected true or false"),
        ({"robot": {"lidar_xyz_m": [1, 2]}}, r"expected 3 values"),
        ({"method": "sgd"}, r"unknown method"),
        ({"ocl": 3}, r"ocl"),
    ],
)
def test_bad_settings_name_the_setting(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        from_mapping(ArteConfig, data)


def test_merge_starts_from_a_given_base() -> None:
    base = ArteConfig(method="off", seed=3)
    cfg = merge(base, {"seed": 4})
    assert cfg.method == "off" and cfg.seed == 4
