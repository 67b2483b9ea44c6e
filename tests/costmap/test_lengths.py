"""Patch and stride are lengths in metres; cell counts follow the map's resolution."""

from __future__ import annotations

import numpy as np
import pytest

from arte.core.errors import ConfigError
from arte.core.types import GridSpec, cells_of
from arte.costmap.build import CostmapConfig, costmap_spec, model_costmap
from arte.learning.wheelnet import WheelPatchNet
from arte.mapping.config import GridMapConfig
from arte.pipeline import ArteConfig
from arte.pipeline.offline import make_model
from arte.supervision.generator import SupervisionConfig


@pytest.mark.parametrize(
    ("length", "res", "even", "cells"),
    [(0.5, 0.05, True, 10), (0.25, 0.05, False, 5), (0.4, 0.1, True, 4), (0.15, 0.05, False, 3)],
)
def test_cells_of_whole_lengths(length: float, res: float, even: bool, cells: int) -> None:
    assert cells_of(length, res, "x", even=even) == cells


@pytest.mark.parametrize(
    ("length", "res", "even", "hint"),
    [
        (0.5, 0.1, True, "0.4 or 0.6 m"),  # 5 cells: odd
        (0.27, 0.05, False, "0.25 or 0.3 m"),  # 5.4 cells
        (0.02, 0.05, False, "0.05 or 0.1 m"),  # under one cell
        (float("nan"), 0.05, False, "finite length"),
        (-0.5, 0.05, True, "finite length"),
    ],
)
def test_cells_of_refuses_lengths_off_the_lattice(
    length: float, res: float, even: bool, hint: str
) -> None:
    with pytest.raises(ConfigError, match="patch_m") as err:
        cells_of(length, res, "patch_m", even=even)
    assert hint in str(err.value)


def test_defaults_are_the_papers_footprint_at_5_cm() -> None:
    cfg = ArteConfig()
    assert cfg.map.resolution_m == 0.05
    assert cfg.patch_cells == 10
    assert cfg.costmap.stride_cells(0.05) == 5
    assert cfg.supervision.patch_cells(0.05) == 10


def test_arte_config_refuses_a_patch_that_does_not_fit_the_map() -> None:
    with pytest.raises(ConfigError, match=r"patch_m = 0.5 m is 5 cells of 0.1 m"):
        ArteConfig(map=GridMapConfig(resolution_m=0.1))
    with pytest.raises(
        ConfigError, match=r"supervision\.patch_m is set but ArteConfig\.costmap\.patch_m"
    ):
        ArteConfig(supervision=SupervisionConfig(patch_m=0.4))


def test_a_coarser_map_scales_the_cell_counts_not_the_footprint() -> None:
    """At 0.1 m cells the same 0.4 m patch / 0.2 m stride is 4 / 2 cells; the model, the
    costmap and the loop agree on it, and the costmap covers the same metres."""
    cfg = ArteConfig(
        method="off",
        map=GridMapConfig(resolution_m=0.1, size_m=8.0),
        supervision=SupervisionConfig(patch_m=0.4),
        costmap=CostmapConfig(patch_m=0.4, stride_m=0.2),
    )
    assert cfg.patch_cells == 4
    model = make_model(cfg)
    assert isinstance(model, WheelPatchNet) and model.patch_size == 4
    spec = GridSpec(0.1, (80, 80), (-4.0, -4.0))
    cs = costmap_spec(spec, cfg.costmap)
    assert cs.resolution_m == pytest.approx(0.2) and cs.shape == (40, 40)
    rng = np.random.default_rng(0)
    cn = rng.uniform(0, 1, (3, 80, 80)).astype(np.float32)
    known = np.ones((80, 80), bool)
    lethal = np.zeros((80, 80), bool)
    fast = model_costmap(model, cn, known, lethal, spec, cfg.costmap)
    plain = model_costmap(model, cn, known, lethal, spec, cfg.costmap, plain=True)
    assert np.allclose(fast.cost, plain.cost, atol=1e-5)
    # a 0.05 m config's model does not fit this map: a clear error, not a wrong costmap
    other = make_model(ArteConfig(method="off"))
    with pytest.raises(Exception, match="patch_size 10 != the config's 4 cells"):
        model_costmap(other, cn, known, lethal, spec, cfg.costmap)
