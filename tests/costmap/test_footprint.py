"""The costmap's footprint is the training footprint: a cell's cost is Π_θ on exactly the
mosaic the sample generator cuts for the robot at that place."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from arte.core import GridSpec, Pose
from arte.core.robot import RobotGeometry
from arte.costmap import CostmapConfig, mean_costmap, model_costmap
from arte.learning.models import RTEModel
from arte.learning.wheelnet import WheelPatchNet
from arte.supervision.patches import cut_wheel_patch

SPEC = GridSpec(0.05, (120, 140), (-3.0, -2.5))
ROBOT = RobotGeometry()


def _inputs(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    cn = rng.uniform(0, 1, (3, *SPEC.shape)).astype(np.float32)
    known = rng.uniform(0, 1, SPEC.shape) > 0.1
    known[:, :15] = False
    lethal = np.zeros(SPEC.shape, bool)
    lethal[60, 70] = True
    return cn, known, lethal


def _expected(model: torch.nn.Module, patch: np.ndarray, k: int) -> tuple[float, np.ndarray]:
    """The costmap's readout of the model on one patch (the default: the median class)."""
    from arte.supervision.cost import median_level

    with torch.no_grad():
        p = torch.softmax(model(torch.from_numpy(patch)[None]), dim=1)[0].numpy()
    return float(median_level(p)), p


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, 0.7, -2.5])
def test_costmap_value_is_the_model_on_the_generators_mosaic(heading: float) -> None:
    torch.manual_seed(1)
    model = WheelPatchNet(num_classes=6)
    cn, known, lethal = _inputs(2)
    cfg = CostmapConfig(headings_rad=(heading,), robot=ROBOT, min_known_fraction=0.0)
    cm = model_costmap(model, cn, known, lethal, SPEC, cfg)
    rng = np.random.default_rng(3)
    hc, wc = cm.spec.shape
    cells = [(0, 0), (hc - 1, wc - 1)] + [
        (int(rng.integers(hc)), int(rng.integers(wc))) for _ in range(40)
    ]
    for i, j in cells:
        # the robot's centre at the costmap cell's centre (odd stride: a map cell's centre)
        x, y = cm.spec.index_to_world(np.array([[i, j]]))[0]
        pose = Pose.from_xyz_rpy(float(x), float(y), 0.0, yaw_rad=heading)
        patch, _ = cut_wheel_patch(cn, known, SPEC, ROBOT.wheel_positions(pose), 10)
        want, _ = _expected(model, patch, 6)
        assert cm.cost[i, j] == pytest.approx(want, abs=1e-5), (i, j)
        assert bool(cm.unknown[i, j]) is False


def test_fast_path_equals_the_plain_path_over_several_headings() -> None:
    torch.manual_seed(0)
    model = WheelPatchNet(num_classes=5, width=8)
    cn, known, lethal = _inputs(4)
    cfg = CostmapConfig(headings_rad=(0.0, math.pi / 2, math.pi, 0.4), robot=ROBOT)
    fast = model_costmap(model, cn, known, lethal, SPEC, cfg)
    plain = model_costmap(model, cn, known, lethal, SPEC, cfg, plain=True)
    np.testing.assert_allclose(fast.cost, plain.cost, atol=1e-5)
    np.testing.assert_allclose(fast.uncertainty, plain.uncertainty, atol=1e-5)
    assert (fast.lethal == plain.lethal).all() and (fast.unknown == plain.unknown).all()


def test_multi_heading_cost_is_the_mean_of_the_headings_probabilities() -> None:
    torch.manual_seed(5)
    model = WheelPatchNet(num_classes=4, width=8)
    cn, known, lethal = _inputs(6)
    headings = (0.0, math.pi / 2)
    cm = model_costmap(model, cn, known, lethal, SPEC, CostmapConfig(headings_rad=headings))
    i, j = 10, 12
    x, y = cm.spec.index_to_world(np.array([[i, j]]))[0]
    probs = []
    for h in headings:
        pose = Pose.from_xyz_rpy(float(x), float(y), 0.0, yaw_rad=h)
        patch, _ = cut_wheel_patch(cn, known, SPEC, ROBOT.wheel_positions(pose), 10)
        probs.append(_expected(model, patch, 4)[1])
    p = np.mean(probs, axis=0)
    from arte.supervision.cost import median_level

    assert cm.cost[i, j] == pytest.approx(float(median_level(p)), abs=1e-5)
    # the first design's readout, E[k], on request
    cfg = CostmapConfig(headings_rad=headings, readout="expected")
    expected = model_costmap(model, cn, known, lethal, SPEC, cfg)
    assert expected.cost[i, j] == pytest.approx(float((p * np.arange(4) / 3).sum()), abs=1e-5)


def test_a_model_without_the_fast_path_gets_the_plain_path() -> None:
    torch.manual_seed(0)
    model = RTEModel(num_classes=3)
    cn, known, lethal = _inputs(7)
    cm = model_costmap(model, cn, known, lethal, SPEC, CostmapConfig())
    x, y = cm.spec.index_to_world(np.array([[8, 9]]))[0]
    patch, _ = cut_wheel_patch(
        cn, known, SPEC, ROBOT.wheel_positions(Pose.from_xyz_rpy(float(x), float(y))), 10
    )
    assert cm.cost[8, 9] == pytest.approx(_expected(model, patch, 3)[0], abs=1e-5)


def test_lethal_under_the_body_and_unknown_from_the_wheel_patches() -> None:
    cn, known, lethal = _inputs(8)
    cm = mean_costmap(cn, known, lethal, SPEC, CostmapConfig(robot=ROBOT))
    centres = cm.spec.cell_centers()
    lx, ly = SPEC.index_to_world(np.array([[60, 70]]))[0]
    dx, dy = lx - centres[0], ly - centres[1]
    # heading 0: a constraint cell under the body rectangle makes the place lethal
    under = (np.abs(dx) <= ROBOT.length_m / 2) & (np.abs(dy) <= ROBOT.width_m / 2)
    clear = (np.abs(dx) > ROBOT.length_m / 2 + 0.06) | (np.abs(dy) > ROBOT.width_m / 2 + 0.06)
    assert cm.lethal[under].all() and cm.lethal.any()
    assert not cm.lethal[clear].any()
    # the unobserved left strip: wheels there see nothing
    assert cm.unknown[:, 0].all()
    assert cm.unknown[0, :].all()  # and wheels beyond the edge of the map neither
    assert not cm.unknown[2:-2, 10:-2].any()


def test_mean_rule_averages_the_observed_cells_of_the_mosaic() -> None:
    cn, known, lethal = _inputs(9)
    cm = mean_costmap(cn, known, lethal, SPEC, CostmapConfig(robot=ROBOT))
    i, j = 12, 20
    x, y = cm.spec.index_to_world(np.array([[i, j]]))[0]
    patch, _ = cut_wheel_patch(
        cn, known, SPEC, ROBOT.wheel_positions(Pose.from_xyz_rpy(float(x), float(y))), 10
    )
    cells = np.abs(patch).sum(axis=0) > 0  # cut_wheel_patch zeroes unknown cells
    assert cm.cost[i, j] == pytest.approx(float(patch.mean(axis=0)[cells].mean()), abs=1e-5)
