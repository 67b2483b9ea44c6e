from __future__ import annotations

import math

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


@pytest.mark.parametrize("stride", [5, 1])
def test_costmap_geometry_puts_cells_at_patch_centres(stride: int) -> None:
    cfg = CostmapConfig(stride_cells=stride)
    cs = costmap_spec(SPEC, cfg)
    assert cs.resolution_m == pytest.approx(0.05 * stride)
    assert cs.shape == ((60 - 10) // stride + 1, (70 - 10) // stride + 1)
    # Costmap cell (i, j) is centred on the patch with top-left map cell (i s, j s).
    centre = cs.index_to_world(np.array([[2, 3]]))[0]
    top_left = SPEC.index_to_world(np.array([[2 * stride, 3 * stride]]))[0] - 0.025
    assert np.allclose(centre, top_left + 0.25)


def test_model_costmap_equals_the_model_on_each_patch(rng: np.random.Generator) -> None:
    torch.manual_seed(0)
    model = WheelPatchNet(num_classes=5)
    cn, known, lethal = _inputs(rng)
    for stride in (5, 1):
        cm = model_costmap(model, cn, known, lethal, SPEC, CostmapConfig(stride_cells=stride))
        for i, j in [(0, 0), (3, 7), (cm.spec.shape[0] - 1, cm.spec.shape[1] - 1)]:
            patch = torch.from_numpy(
                cn[:, i * stride : i * stride + 10, j * stride : j * stride + 10]
            )
            with torch.no_grad():
                p = torch.softmax(model(patch[None]), dim=1)[0]
            expected = float((p * torch.arange(5) / 4).sum())
            entropy = float(-(p * p.log()).sum() / math.log(5))
            assert cm.cost[i, j] == pytest.approx(expected, abs=1e-5)
            if not cm.unknown[i, j]:
                assert cm.uncertainty[i, j] == pytest.approx(entropy, abs=1e-5)
    assert model.training  # the costmap leaves the training mode as it was


def test_lethal_and_unknown_masks_follow_the_patch(rng: np.random.Generator) -> None:
    cn, known, lethal = _inputs(rng)
    cm = mean_costmap(cn, known, lethal, SPEC, CostmapConfig(stride_cells=5))
    # Map cell (30, 40) is in patches with top-left rows 25, 30 and cols 35, 40.
    assert set(zip(*np.nonzero(cm.lethal), strict=True)) == {(5, 7), (5, 8), (6, 7), (6, 8)}
    # Columns < 20 unknown: patches starting at cols 0, 5, 10 see < 50 %; col 15 exactly 50 %.
    assert cm.unknown[:, :3].all()
    assert not cm.unknown[:, 3:].any()
    # Mean cost averages the observed cells only.
    i, j = 2, 3
    sub = cn[:, 10:20, 15:25].mean(0)[known[10:20, 15:25]]
    assert cm.cost[i, j] == pytest.approx(float(sub.mean()), abs=1e-5)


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
