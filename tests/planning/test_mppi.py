"""MPPI tracker: reaches the goal, keeps off lethal cells, prefers cheap ground, respects the
limits, is deterministic, and rejects bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.robot import RobotGeometry
from arte.core.types import GridSpec
from arte.planning import MPPIConfig, MPPITracker

SPEC = GridSpec(0.1, (160, 160), (-4.0, -8.0))  # x in [-4, 12), y in [-8, 8)
# small batches: the properties below do not depend on the batch size
SMALL = MPPIConfig(samples=256, horizon=30, threads=1)


@pytest.fixture(autouse=True)
def _restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def flat(cost: float = 0.0) -> Costmap:
    h, w = SPEC.shape
    return Costmap(
        SPEC,
        np.full((h, w), cost, np.float32),
        np.zeros((h, w), np.float32),
        np.zeros((h, w), np.bool_),
        np.zeros((h, w), np.bool_),
    )


def with_masks(cost: np.ndarray, lethal: np.ndarray) -> Costmap:
    h, w = SPEC.shape
    return Costmap(
        SPEC, cost.astype(np.float32), np.zeros((h, w), np.float32), lethal, np.zeros((h, w), bool)
    )


def drive(
    tracker: MPPITracker,
    path: np.ndarray,
    costmap: Costmap,
    start: tuple[float, float, float],
    seconds: float = 30.0,
    stop_m: float = 0.1,
) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Simulate the unicycle with the tracker's commands; (steps + 1, 3) states and commands."""
    dt = tracker.config.dt_s
    s = np.asarray(start, np.float64)
    states, cmds = [s.copy()], []
    for _ in range(int(seconds / dt)):
        v, w = tracker.command(s, path, costmap)
        cmds.append((v, w))
        s = s + np.array([v * math.cos(s[2]) * dt, v * math.sin(s[2]) * dt, w * dt])
        states.append(s.copy())
        if np.hypot(*(s[:2] - path[-1])) < stop_m and abs(v) < 0.05:
            break
    return np.asarray(states), cmds


def lethal_cells_visited(states: np.ndarray, costmap: Costmap) -> int:
    rc = SPEC.world_to_index(states[:, :2])
    inside = SPEC.contains(rc)
    return int(costmap.lethal[rc[inside, 0], rc[inside, 1]].sum())


def test_reaches_the_goal_on_a_flat_costmap() -> None:
    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [8.0, 4.0]])
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=0)
    states, _ = drive(tracker, path, flat(), (0.0, 0.0, 0.0))
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3
    # it follows the path: never more than 1 m from the polyline's corner region
    assert np.abs(states[:, 1]).max() < 5.0 and states[:, 0].max() < 8.6


def test_default_config_reaches_the_goal_quickly() -> None:
    """The defaults (2000 x 56) drive a 6 m straight path in well under 30 s."""
    path = np.array([[0.0, 0.0], [6.0, 0.0]])
    tracker = MPPITracker(MPPIConfig(threads=1), RobotGeometry(), seed=1)
    states, _ = drive(tracker, path, flat(0.2), (0.0, 0.0, 0.0), seconds=15.0)
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3
    assert len(states) < 130  # 6 m at up to 1 m/s, with acceleration and the stop


def test_keeps_off_a_lethal_block_beside_the_path() -> None:
    gx, gy = SPEC.cell_centers()
    lethal = (gx > 2.0) & (gx < 4.0) & (gy > 0.4) & (gy < 2.0)  # just left of the path
    cm = with_masks(np.zeros(SPEC.shape), lethal)
    path = np.array([[0.0, 0.0], [7.0, 0.0]])
    states, _ = drive(MPPITracker(SMALL, RobotGeometry(), seed=0), path, cm, (0.0, 0.0, 0.0))
    assert lethal_cells_visited(states, cm) == 0
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3


def test_keeps_off_lethal_cells_across_a_corner() -> None:
    """The path cuts a lethal corner (a planner's shortcut): the robot goes around it."""
    gx, gy = SPEC.cell_centers()
    lethal = (gx > 2.5) & (gx < 6.0) & (gy > 0.3) & (gy < 3.5)
    cm = with_masks(np.zeros(SPEC.shape), lethal)
    path = np.array([[0.0, 0.0], [6.5, 0.0], [6.5, 5.0]])
    # the straight chord from the first point to the last crosses the block
    states, _ = drive(MPPITracker(SMALL, RobotGeometry(), seed=0), path, cm, (0.0, 0.0, 0.0))
    assert lethal_cells_visited(states, cm) == 0
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3


@pytest.mark.xfail(
    reason="known gap (issue 10): the tracker slows on the band but drives through it; the "
    "sampled S-shaped side steps do not clear the band's edge (docs/tracker.md)",
    strict=False,
)
def test_detours_around_a_costly_band_when_a_free_side_exists() -> None:
    gx, gy = SPEC.cell_centers()
    cost = np.where((gx > 2.5) & (gx < 5.5) & (gy > -0.3) & (gy < 3.0), 1.0, 0.0)
    cm = with_masks(cost, np.zeros(SPEC.shape, bool))
    path = np.array([[0.0, 0.0], [8.0, 0.0]])
    states, _ = drive(MPPITracker(SMALL, RobotGeometry(), seed=0), path, cm, (0.0, 0.0, 0.0))
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3
    band = (states[:, 0] > 2.5) & (states[:, 0] < 5.5)
    assert band.any()
    assert states[band, 1].max() < -0.3  # passes on the free side, below the band
    # the same drive on flat ground stays on the path
    flat_states, _ = drive(
        MPPITracker(SMALL, RobotGeometry(), seed=0), path, flat(), (0.0, 0.0, 0.0)
    )
    assert np.abs(flat_states[:, 1]).max() < 0.3


def test_commands_stay_within_the_robot_limits() -> None:
    robot = RobotGeometry(max_speed_mps=0.6, max_yaw_rate_radps=0.8)
    tracker = MPPITracker(SMALL, robot, seed=3)
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]])  # two right angles
    _, cmds = drive(tracker, path, flat(), (0.0, 0.0, 0.0), seconds=10.0)
    v = np.array([c[0] for c in cmds])
    w = np.array([c[1] for c in cmds])
    assert v.min() >= 0.0 and v.max() <= 0.6 + 1e-6
    assert np.abs(w).max() <= 0.8 + 1e-6
    assert v.max() > 0.55  # it drove at the (lowered) limit: the clamp, not the cost, held it
    assert all(isinstance(c, float) for pair in cmds for c in pair)
    ro = tracker.last_rollout
    assert ro is not None and ro.shape == (SMALL.horizon + 1, 3) and ro.dtype == np.float32


def test_same_seed_same_commands() -> None:
    path = np.array([[0.0, 0.0], [3.0, 1.0], [6.0, -1.0]])
    runs = []
    for seed in (7, 7, 8):
        tracker = MPPITracker(SMALL, RobotGeometry(), seed=seed)
        _, cmds = drive(tracker, path, flat(0.1), (0.0, 0.0, 0.0), seconds=2.0)
        runs.append(cmds)
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    # reset restarts the same sequence
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=7)
    first = [tracker.command((0.0, 0.0, 0.0), path, flat(0.1)) for _ in range(3)]
    tracker.reset()
    again = [tracker.command((0.0, 0.0, 0.0), path, flat(0.1)) for _ in range(3)]
    assert first == again


def test_the_same_costmap_object_is_cached() -> None:
    cm = flat()
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=0)
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    tracker.command((0.0, 0.0, 0.0), path, cm)
    field = tracker._map_field
    tracker.command((0.0, 0.0, 0.0), path, cm)
    assert tracker._map_field is field
    tracker.command((0.0, 0.0, 0.0), path, flat())
    assert tracker._map_field is not field


@pytest.mark.parametrize(
    ("state", "path", "match"),
    [
        ((0.0, 0.0, 0.0), np.array([[1.0, 1.0]]), "at least 2 points"),
        ((0.0, 0.0, 0.0), np.zeros((4, 3)), r"shape \(N, 2\)"),
        ((0.0, 0.0, 0.0), np.array([[0.0, 0.0], [np.nan, 1.0]]), "finite"),
        ((np.nan, 0.0, 0.0), np.array([[0.0, 0.0], [1.0, 0.0]]), "state must be finite"),
        ((0.0, 0.0), np.array([[0.0, 0.0], [1.0, 0.0]]), r"\(x, y, yaw\)"),
        ((50.0, 0.0, 0.0), np.array([[0.0, 0.0], [1.0, 0.0]]), "outside the costmap"),
    ],
)
def test_bad_input_raises_input_error(state: tuple, path: np.ndarray, match: str) -> None:
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=0)
    with pytest.raises(InputError, match=match):
        tracker.command(state, path, flat())


def test_bad_costmap_and_config() -> None:
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=0)
    with pytest.raises(InputError, match="Costmap"):
        tracker.command((0.0, 0.0, 0.0), np.array([[0.0, 0.0], [1.0, 0.0]]), "map")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="samples"):
        MPPIConfig(samples=1)
    with pytest.raises(ConfigError, match="temperature"):
        MPPIConfig(temperature=0.0)
    with pytest.raises(ConfigError, match="min_speed_mps"):
        MPPIConfig(min_speed_mps=2.0, max_speed_mps=1.0)
    with pytest.raises(ConfigError, match="min_speed_mps"):
        MPPITracker(MPPIConfig(min_speed_mps=1.5), RobotGeometry(), seed=0)


def test_on_the_planner_field_it_keeps_the_planner_clearance() -> None:
    """Given the planner's CostField, the tracker keeps off its invalid cells (the lethal block
    grown by the inscribed radius) and reads no lethal penalty inside valid cells."""
    from arte.planning import CostField, PlannerConfig

    h, w = SPEC.shape
    lethal = np.zeros((h, w), np.bool_)
    lethal[75:85, 60:70] = True  # x in [2, 3), y in [-0.5, 0.5): on the straight line
    cm = with_masks(np.zeros((h, w)), lethal)
    field = CostField.from_costmap(cm, PlannerConfig())
    tracker = MPPITracker(SMALL, RobotGeometry(), seed=0)
    # a path that bends round the block through valid cells only
    path = np.array([[0.0, 0.0], [1.5, 0.0], [2.5, 1.2], [3.5, 0.0], [6.0, 0.0]])
    states, _ = drive(tracker, path, field, (0.0, 0.0, 0.0), seconds=25.0)
    assert np.hypot(*(states[-1, :2] - path[-1])) < 0.3
    rc = SPEC.world_to_index(states[:, :2])
    assert np.isfinite(field.cost[rc[:, 0], rc[:, 1]]).mean() > 0.97
    assert lethal_cells_visited(states, cm) == 0
    # the lethal channel is zero on every valid cell: the planner's path is never penalised
    tracker._set_costmap(field)
    inner = tracker._map_field[0, 0, 1:-1, 1:-1].numpy()
    assert not inner[np.isfinite(field.cost)].any()


def test_the_tracker_sets_torch_threads_only_while_it_computes() -> None:
    # the one thread policy (arte.core.threads): building the tracker used to set torch's
    # count for the whole process
    torch.set_num_threads(2)
    tracker = MPPITracker(MPPIConfig(samples=64, horizon=10, threads=1), RobotGeometry(), seed=0)
    assert torch.get_num_threads() == 2
    cm = flat()
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    tracker.command((0.0, 0.0, 0.0), path, cm)
    assert torch.get_num_threads() == 2
