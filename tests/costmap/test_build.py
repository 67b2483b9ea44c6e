from __future__ import annotations

import numpy as np
import pytest
import torch

from arte.core import GridSpec, InputError
from arte.costmap import CostmapConfig, costmap_spec, mean_costmap, model_costmap
from arte.learning.wheelnet import WheelPatchNet

SPEC = GridSpec(0.05, (60, 70), (-1.5, -2.0))


def _inputs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cn = rng.uniform(0, 1, (3, 60, 70)).astype(np.float32)
    known = np.ones((60, 70), bool)
    known[:, :20] = False
    lethal = np.zeros((60, 70), bool)
    lethal[30, 40] = True
    return cn, known, lethal


@pytest.mark.parametrize("stride", [5, 1, 3])
def test_costmap_geometry_shares_the_maps_origin(stride: int) -> None:
    cfg = CostmapConfig(stride_m=0.05 * stride)
    cs = costmap_spec(SPEC, cfg)
    assert cs.resolution_m == pytest.approx(0.05 * stride)
    assert cs.shape == (60 // stride, 70 // stride)
    assert cs.origin_xy == SPEC.origin_xy
    # Costmap cell (i, j) covers map cells (s i .. s i + s - 1); odd s: centred on one of them.
    centre = cs.index_to_world(np.array([[2, 3]]))[0]
    cell = SPEC.index_to_world(np.array([[2 * stride + stride // 2, 3 * stride + stride // 2]]))
    assert np.allclose(centre, cell[0])


def test_model_costmap_leaves_the_training_mode_as_it_was(rng: np.random.Generator) -> None:
    torch.manual_seed(0)
    model = WheelPatchNet(num_classes=5)
    cn, known, lethal = _inputs(rng)
    cm = model_costmap(model, cn, known, lethal, SPEC, CostmapConfig())
    assert model.training
    assert ((cm.cost >= 0) & (cm.cost <= 1)).all()
    assert (cm.uncertainty[cm.unknown] == 1.0).all()


def test_bad_inputs_are_named(rng: np.random.Generator) -> None:
    cn, known, lethal = _inputs(rng)
    with pytest.raises(InputError, match="cn must be"):
        mean_costmap(cn.astype(np.float64), known, lethal, SPEC)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="known must be"):
        mean_costmap(cn, known[:5], lethal, SPEC)
    with pytest.raises(InputError, match="patch_size"):
        model_costmap(WheelPatchNet(patch_size=8), cn, known, lethal, SPEC)
    with pytest.raises(InputError, match="stride must divide"):
        WheelPatchNet().dense(torch.zeros(1, 3, 20, 20), stride=2)
