"""A short closed loop: simulator, ARTE (Mean), global costmap, RRTx and MPPI, start to goal."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from arte.core.costmap import Costmap
from arte.core.errors import InputError
from arte.core.world import StepOutput
from arte.pipeline import Arte, ArteConfig, CycleResult
from arte.runners.episode import NavigateConfig, navigate
from arte.runners.episode_files import write_navigation
from arte.runners.observer import Observer, each_cycle
from arte.sim import Rock, SimWorld
from tests.sim.conftest import flat_world

ROCK = Rock(-4.0, 0.0, 0.8, 0.6)  # on the straight line from the start (-10, 0) to the goal


@pytest.fixture(scope="module")
def run() -> tuple[SimWorld, object]:
    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    cfg = replace(NavigateConfig(), max_time_s=60.0)
    res = navigate(world, arte, cfg, seed=0)
    arte.close()
    return world, res


def test_the_robot_reaches_the_goal_around_the_rock(run) -> None:  # type: ignore[no-untyped-def]
    _, res = run
    assert res.success and res.reason == "goal", res.message
    assert res.goal_distance_m <= 1.0 + 0.1  # the world's goal radius
    # it went around: no point of the driven (true) trajectory within the rock's radius of its
    # centre, and the path is longer than the straight 12 m
    d = np.hypot(res.true_xy[:, 0] - ROCK.x, res.true_xy[:, 1] - ROCK.y)
    assert d.min() > ROCK.radius_m
    assert 11.0 < res.path_length_m < 20.0
    assert res.replans > 5 and res.no_path_cycles == 0
    assert res.pmi["top5"]["z"] > 0 and set(res.pmi) == {"max", "top1", "top5"}
    assert {"arte", "fuse", "replan", "track", "cycle"} <= set(res.timings_ms)


def test_the_run_writes_its_summary_log_and_picture(run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, res = run
    paths = write_navigation(res, tmp_path)
    summary = json.loads(paths["summary"].read_text())
    assert summary["success"] is True and summary["reason"] == "goal"
    assert summary["pmi"]["max"].keys() == {"z", "roll", "pitch", "yaw"}
    rec = summary["recovery"]
    assert rec.keys() == {"footprint_clears", "cells_cleared", "grid_plans", "grid_cycles",
                          "backups", "spins", "time_s", "exhausted", "stalls",
                          "cells_blocked"}  # fmt: skip
    assert rec["backups"] == rec["spins"] == rec["stalls"] == 0 and rec["exhausted"] is False
    # the mission boundary: the world's extent less the margin, in the world frame
    hx, hy = run[0].terrain.half_extent_m
    bound = np.asarray(summary["boundary_xy_world"])
    assert bound.min(axis=0) == pytest.approx([-hx + 1.5, -hy + 1.5])
    assert bound.max(axis=0) == pytest.approx([hx - 1.5, hy - 1.5])
    with np.load(paths["imu"]) as z:
        assert len(z["stamps_s"]) == len(res.imu) > 1000
    assert paths["png"].stat().st_size > 10_000


def test_a_timeout_ends_cleanly_and_says_so() -> None:
    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    res = navigate(world, arte, replace(NavigateConfig(), max_time_s=3.0), seed=0)
    arte.close()
    assert not res.success and res.reason == "timeout" and "out of time" in res.message


def test_observers_see_every_cycle_and_the_planner_fuses_the_local_costmap_given() -> None:
    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    seen: list[tuple[float, bool]] = []
    given: list[Costmap] = []

    def observe(step: StepOutput, res: CycleResult, loop: Arte) -> None:
        assert loop is arte
        seen.append((step.time_s, res.costmap_updated))

    def local(cm: Costmap) -> Costmap:
        assert cm is arte.costmap
        given.append(cm)
        return replace(cm, cost=np.full_like(cm.cost, 0.25))

    class Told(Observer[StepOutput]):
        def __init__(self) -> None:
            self.events: list[str] = []

        def start(self, arte: Arte) -> None:
            self.events.append("start")

        def cycle(self, step: StepOutput, result: CycleResult, arte: Arte) -> None:
            self.events.append("cycle")

        def end(self, arte: Arte) -> None:
            self.events.append("end")

    told = Told()
    res = navigate(
        world, arte, replace(NavigateConfig(), max_time_s=2.0), seed=0,
        observers=[each_cycle(observe), Observer(), told], local_costmap=local,
    )  # fmt: skip
    arte.close()
    # the start before the first cycle, the end after the last
    assert told.events == ["start", *["cycle"] * len(seen), "end"]
    # one call a control period, in order; the transform took every new local costmap
    assert len(seen) == len(res.odom_xy) and [t for t, _ in seen] == sorted(t for t, _ in seen)
    assert len(given) == sum(u for _, u in seen) > 0
    known = ~res.costmap.unknown & ~res.costmap.lethal
    assert known.any() and np.all(res.costmap.cost[known] == np.float32(0.25))


def test_the_seen_map_observer_takes_every_scan_the_loop_placed() -> None:
    from arte.experiments.table2 import seen_map_observer
    from arte.runners.truth import world_grid_map

    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    gmap = world_grid_map(world)
    assert not gmap.layers().known.any()
    res = navigate(
        world, arte, replace(NavigateConfig(), max_time_s=2.0), seed=0,
        observers=[seen_map_observer(arte, gmap)],
    )  # fmt: skip
    arte.close()
    assert arte.scans > 0 and not res.success
    # the map of everything seen knows at least as many cells as the loop's own (rolling) map
    seen, own = gmap.layers().known, arte.map.layers().known
    assert seen.sum() >= own.sum() > 0


def test_a_start_outside_the_mission_boundary_is_refused_in_world_coordinates() -> None:
    # the start (-10, 0) lies west of a boundary that begins at x = -5: refused before any
    # cycle, in the world frame the operator gave it in (it used to back up and spin until the
    # time limit)
    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    box = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])  # a numpy array
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    with pytest.raises(InputError, match=r"start \(-10\.0\d*, 0\.0\d*\) .*outside the mission"):
        navigate(world, arte, replace(NavigateConfig(), boundary_xy=box), seed=0)
    arte.close()


def test_a_goal_outside_the_mission_boundary_is_refused_in_world_coordinates() -> None:
    world = flat_world(rocks=(ROCK,))
    world.goal = (9.0, 0.0)
    box = [[-12.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-12.0, 5.0]]  # lists, not tuples
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    with pytest.raises(InputError, match=r"goal \(9\.0\d*, 0\.0\d*\) .*outside the mission") as e:
        navigate(world, arte, replace(NavigateConfig(), boundary_xy=box), seed=0)
    assert "lethal" not in str(e.value) and "world frame" in str(e.value)
    arte.close()


def test_a_numpy_boundary_runs_and_its_run_is_written(tmp_path: Path) -> None:
    # any sequence of (x, y) is a polygon: a numpy array used to run to the end and then lose
    # every output (TypeError while writing)
    world = flat_world(rocks=(ROCK,))
    world.goal = (2.0, 0.0)
    box = np.array([[-12.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-12.0, 6.0]])
    cfg = replace(NavigateConfig(), max_time_s=2.0, boundary_xy=box)
    assert isinstance(cfg.boundary_xy, tuple) and cfg.boundary_xy[0] == (-12.0, -6.0)
    arte = Arte(ArteConfig(method="mean", robot=world.robot.geometry()))
    res = navigate(world, arte, cfg, seed=0)
    arte.close()
    paths = write_navigation(res, tmp_path)
    summary = json.loads(paths["summary"].read_text())
    assert summary["boundary_xy_world"][0] == [-12.0, -6.0]


def test_run_navigation_says_each_stage_as_it_starts(tmp_path: Path) -> None:
    # `arte navigate --method eru` on an empty cache used to print nothing for 76 s: the
    # offline tour ran before the drive's first progress. Each stage is now said at its start.
    from arte.pipeline import save_offline, train_offline
    from arte.runners.episode import run_navigation
    from tests.pipeline.synthetic import BEFORE, TYPES, mixed

    heard: list[str] = []
    off = tmp_path / "off.pt"
    samples = mixed(list(TYPES), 20, BEFORE, np.random.default_rng(0))
    save_offline(train_offline(samples, ArteConfig(method="off")), off)
    res = run_navigation(
        "env1", "online", "eru", 0, off, replace(NavigateConfig(), max_time_s=1.0),
        tmp_path / "cache", status=heard.append,
    )  # fmt: skip
    assert res.reason == "timeout"
    assert [line.split()[0] for line in heard] == ["building", "driving"], heard
    heard.clear()
    run_navigation("env1", "online", "mean", 0, None, replace(NavigateConfig(), max_time_s=1.0),
                   tmp_path / "cache", status=heard.append)  # fmt: skip
    assert heard[0].startswith("building env1/online") and "mean" in heard[1]
