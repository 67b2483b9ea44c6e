"""The closed loop's decisions on synthetic costmaps with a kinematic robot: RRTx plans and MPPI
tracks on one objective (through a gap, without dithering), and the robot recovers (footprint
clearing, backups, spins), bounded and counted."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from arte.core import Costmap, GridSpec
from arte.core.errors import ConfigError
from arte.core.robot import RobotGeometry
from arte.planning import GlobalCostmap, GlobalMapConfig, MPPIConfig, PlannerConfig
from arte.planning.navigator import LoopConfig, Navigator, NavigatorCounts, RecoveryConfig

ROBOT = RobotGeometry()
SMALL = MPPIConfig(samples=400, horizon=40, threads=1)
LOOP = LoopConfig(initial_samples=3000, samples_per_replan=100, tracker=SMALL)
GOAL = (14.0, 0.0)


@pytest.fixture(autouse=True)
def _restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def _gmap(lethal_of: callable) -> GlobalCostmap:
    """A 20 m global map (x in [-2, 18], y in [-10, 10]) fused from one fully known costmap
    whose lethal cells are `lethal_of(x, y)` (cell centres)."""
    gmap = GlobalCostmap(GlobalMapConfig(0.1, 20.0), center_xy=(8.0, 0.0))
    spec = GridSpec(0.1, gmap.spec.shape, gmap.spec.origin_xy)
    gx, gy = spec.cell_centers()
    h, w = spec.shape
    lethal = np.asarray(lethal_of(gx, gy), np.bool_)
    cost = np.full((h, w), 0.1, np.float32)
    gmap.fuse(Costmap(spec, cost, np.zeros((h, w), np.float32), lethal, np.zeros((h, w), bool)))
    return gmap


def _wall_with_gap(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """A 0.5 m wall across x = 7.5-8 m with a 1.4 m gap at y in [0.8, 2.2]."""
    return (gx > 7.5) & (gx < 8.0) & ~((gy > 0.8) & (gy < 2.2))


def _drive(nav: Navigator, start: tuple[float, float, float], seconds: float) -> np.ndarray:
    """Unicycle kinematics under the navigator's commands, 10 Hz; (steps + 1, 3) states, until
    within 0.5 m of the goal."""
    s = np.asarray(start, np.float64)
    states = [s.copy()]
    dt = 0.1
    for k in range(int(round(seconds / dt))):
        v, w = nav.step(k * dt, tuple(s))
        s = s + np.array([v * math.cos(s[2]) * dt, v * math.sin(s[2]) * dt, w * dt])
        states.append(s.copy())
        if math.hypot(s[0] - GOAL[0], s[1] - GOAL[1]) < 0.5:
            break
    return np.asarray(states)


def test_the_tracker_follows_the_planned_path_through_a_gap_without_dithering() -> None:
    gmap = _gmap(_wall_with_gap)
    nav = Navigator(gmap, GOAL, ROBOT, LOOP, seed=0)
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=60.0)
    d_goal = np.hypot(states[:, 0] - GOAL[0], states[:, 1] - GOAL[1])
    assert d_goal[-1] < 0.5, f"stopped {d_goal[-1]:.2f} m from the goal"
    # net progress toward the goal in every 5 s window (no dithering in front of the gap)
    win = 50
    gains = d_goal[: -win : win // 2] - d_goal[win :: win // 2][: len(d_goal[: -win : win // 2])]
    assert len(gains) >= 3 and gains.min() > 0.5, gains
    # through the gap, its body clear of the wall: the centre stays outside the inscribed zone
    # of the planner (less a cell of the tracker's bilinear reading)
    lethal = gmap.costmap().lethal
    rc = np.argwhere(lethal)
    wall = gmap.spec.index_to_world(rc)
    clearance = np.min(np.hypot(states[:, None, 0] - wall[None, :, 0],
                                states[:, None, 1] - wall[None, :, 1]), axis=1)  # fmt: skip
    assert clearance.min() > 0.3, clearance.min()
    assert nav.no_path == 0 and nav.robot_on_invalid == 0
    assert nav.recovery["backups"] == nav.recovery["spins"] == nav.recovery["stalls"] == 0


def test_a_stalled_robot_blocks_the_ground_ahead_and_backs_away() -> None:
    # the wheels turn but the robot does not move (mud): after `stall_s` the strip before its
    # front is blocked in the global map and it backs up, then plans around the strip
    gmap = _gmap(lambda gx, gy: np.zeros_like(gx, bool))
    nav = Navigator(gmap, GOAL, ROBOT, LOOP, seed=0)
    pose = (2.0, 0.0, 0.0)
    cmds = [nav.step(0.1 * k, pose) for k in range(25)]
    assert all(v > 0.05 for v, _ in cmds[5:19]), cmds  # driving on, for 2 s, not moving
    rec = nav.recovery
    assert rec["stalls"] == 1 and rec["backups"] == 1 and rec["cells_blocked"] > 0
    assert cmds[-1] == (-LOOP.recovery.backup_speed_mps, 0.0)
    blocked = gmap.spec.index_to_world(np.argwhere(gmap.blocked))
    front = pose[0] + 0.5 * ROBOT.length_m
    assert blocked[:, 0].min() >= front - 0.1 and blocked[:, 0].max() <= front + 0.6
    assert np.abs(blocked[:, 1]).max() <= 0.5 * ROBOT.width_m + 0.1
    assert nav.costmap.lethal[
        np.argwhere(gmap.blocked)[:, 0], np.argwhere(gmap.blocked)[:, 1]
    ].all()
    # a robot that moves never stalls; one that stands while told to stand neither
    still = Navigator(_gmap(_ring), GOAL, ROBOT, replace(LOOP, recovery=RecoveryConfig(
        max_actions=0)), seed=0)  # fmt: skip
    for k in range(40):
        still.step(0.1 * k, pose)
    assert still.recovery["stalls"] == 0


def test_on_a_lethal_cell_the_footprint_is_cleared_and_the_robot_drives_on() -> None:
    # the robot stands inside a 1 m lethal patch (a fringe that turned lethal under it)
    gmap = _gmap(lambda gx, gy: (np.abs(gx - 2.0) < 0.5) & (np.abs(gy) < 0.5))
    nav = Navigator(gmap, GOAL, ROBOT, LOOP, seed=0)
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=40.0)
    rec = nav.recovery
    assert rec["footprint_clears"] == 1 and rec["cells_cleared"] > 50
    assert gmap.traversed.sum() >= rec["cells_cleared"]
    assert math.hypot(states[-1, 0] - GOAL[0], states[-1, 1] - GOAL[1]) < 0.5
    assert rec["backups"] == rec["spins"] == 0 and not rec["exhausted"]
    # the cleared cells stay clear when a later local costmap says lethal again
    again = _gmap(lambda gx, gy: (np.abs(gx - 2.0) < 0.5) & (np.abs(gy) < 0.5)).costmap()
    gmap.fuse(again)
    assert not gmap.costmap().lethal[gmap.traversed].any()


def test_when_rrtx_has_no_path_yet_the_grid_plans_and_the_robot_drives_on() -> None:
    """A gap two valid cells across (0.8 m less the inscribed zones): RRTx with 20 samples and
    no growth has no path; the grid reference (complete) has, and MPPI tracks it."""

    def narrow(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        return (gx > 7.5) & (gx < 8.0) & ~((gy > 1.1) & (gy < 1.9))

    loop = LoopConfig(initial_samples=20, samples_per_replan=0, tracker=SMALL)
    nav = Navigator(_gmap(narrow), GOAL, ROBOT, loop, seed=0)
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=60.0)
    assert math.hypot(states[-1, 0] - GOAL[0], states[-1, 1] - GOAL[1]) < 0.5
    rec = nav.recovery
    assert rec["grid_plans"] >= 1 and rec["grid_cycles"] > 10
    assert rec["backups"] == rec["spins"] == 0
    i = int(np.argmin(np.abs(states[:, 0] - 7.75)))
    assert 1.2 < states[i, 1] < 1.8  # through the gap
    # without the fallback it stands, then spends its motions
    off = LoopConfig(initial_samples=20, samples_per_replan=0, tracker=SMALL,
                     recovery=RecoveryConfig(grid_fallback=False, max_actions=2))  # fmt: skip
    nav = Navigator(_gmap(narrow), GOAL, ROBOT, off, seed=0)
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=10.0)
    assert nav.recovery["grid_plans"] == 0 and nav.recovery["exhausted"]
    assert states[:, 0].max() < 2.1


def _ring(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """A lethal ring round the goal: no path."""
    r = np.hypot(gx - GOAL[0], gy - GOAL[1])
    return (r > 1.5) & (r < 2.0)


def test_with_no_path_it_backs_up_and_spins_within_its_budget() -> None:
    rc = RecoveryConfig(no_path_s=1.0, backup_m=0.3, max_actions=4, max_time_s=60.0)
    loop = LoopConfig(initial_samples=1000, samples_per_replan=50, tracker=SMALL, recovery=rc)
    nav = Navigator(_gmap(_ring), GOAL, ROBOT, loop, seed=0)
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=30.0)
    rec = nav.recovery
    assert rec["backups"] == 2 and rec["spins"] == 2 and rec["exhausted"]
    assert nav.no_path > 0 and rec["footprint_clears"] == 0
    # backup 0.3 m (heading 0), spin +pi/2, backup 0.3 m (heading pi/2), spin -pi/2
    assert states[-1, :2] == pytest.approx([1.7, -0.3], abs=0.05)
    assert states[:, 2].max() == pytest.approx(math.pi / 2, abs=0.1)
    assert states[-1, 2] == pytest.approx(0.0, abs=0.1)
    assert 4 * 1.5 <= rec["time_s"] <= 4 * 2.2
    # the counts a run's summary takes: a copy, the navigator's own counters unchanged by it
    counts = nav.counts()
    assert (counts.replans, counts.no_path) == (nav.replans, nav.no_path) and counts.replans > 0
    assert counts.robot_on_invalid == nav.robot_on_invalid and counts.recovery == rec
    counts.recovery["backups"] = 99
    assert nav.recovery["backups"] == 2
    assert NavigatorCounts().recovery == {} and NavigatorCounts().replans == 0


def test_it_does_not_back_into_a_lethal_cell() -> None:
    rc = RecoveryConfig(max_actions=1)
    loop = LoopConfig(initial_samples=1000, samples_per_replan=50, tracker=SMALL, recovery=rc)
    # no path, and a wall 0.6 m behind the robot's centre (within the backup's sweep)
    nav = Navigator(_gmap(lambda gx, gy: _ring(gx, gy) | (np.abs(gx - 1.3) < 0.1)), GOAL, ROBOT,
                    loop, seed=0)  # fmt: skip
    states = _drive(nav, (2.0, 0.0, 0.0), seconds=8.0)
    assert nav.recovery["backups"] == 0 and nav.recovery["spins"] == 1
    assert states[:, 0].min() > 1.99


def test_the_same_seed_gives_the_same_drive() -> None:
    loop = LoopConfig(initial_samples=1500, samples_per_replan=50, tracker=SMALL)
    a = _drive(Navigator(_gmap(_wall_with_gap), GOAL, ROBOT, loop, seed=3), (2.0, 0.0, 0.0), 6.0)
    b = _drive(Navigator(_gmap(_wall_with_gap), GOAL, ROBOT, loop, seed=3), (2.0, 0.0, 0.0), 6.0)
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "kw", [{"backup_speed_mps": 0.0}, {"max_actions": -1}, {"no_path_s": math.nan}]
)
def test_recovery_config_is_checked(kw: dict) -> None:
    with pytest.raises(ConfigError):
        RecoveryConfig(**kw)


def test_the_planner_is_bounded_in_the_loop_too() -> None:
    box = ((0.0, -3.0), (16.0, -3.0), (16.0, 3.0), (0.0, 3.0))
    loop = LoopConfig(initial_samples=1500, tracker=SMALL, planner=PlannerConfig(boundary_xy=box))
    # the gap lies inside; with the gap closed the way round (|y| > 3 m) is outside the box
    nav = Navigator(_gmap(lambda gx, gy: (gx > 7.5) & (gx < 8.0)), GOAL, ROBOT, loop, seed=0)
    nav.step(0.0, (2.0, 0.0, 0.0))
    assert len(nav.path()) == 0
    free = Navigator(_gmap(_wall_with_gap), GOAL, ROBOT, loop, seed=0)
    free.step(0.0, (2.0, 0.0, 0.0))
    p = free.path()
    assert len(p) >= 2 and (np.abs(p[:, 1]) < 3.0).all() and (p[:, 0] < 16.0).all()
