"""ARTE's costmap joined to the planner: `Drive` takes each new local costmap of an `Arte` loop,
fuses it into the global costmap (`arte.planning.global_map.GlobalCostmap`), and asks the
`Navigator` (RRTx plans, MPPI tracks, recovery) for the plan and the command at a pose and a
time, all in the costmap's frame (odometry).

The simulator episode (`arte.runners.episode`) and the live ROS node (`arte.ros.node`) plan
through it, so a goal given to the node is planned for as an episode plans for it. The
navigator is built at the first `step` (or `start`) from the costmaps fused so far; until then
the costmaps go into the global map alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from arte.core.costmap import Costmap
from arte.core.robot import RobotGeometry
from arte.core.stats import RunningStats
from arte.pipeline.arte import Arte, CycleResult
from arte.planning.global_map import GlobalCostmap, GlobalMapConfig
from arte.planning.navigator import LoopConfig, Navigator, NavigatorCounts

LocalCostmap = Callable[[Costmap], Costmap]
"""The costmap fused in place of the loop's new local costmap (the Oracle's true cost,
`arte.experiments.oracle`)."""


class Drive:
    """ARTE → Navigator (see the module docstring).

    Args:
        goal_xy: the goal, in the costmap's frame.
        robot: the robot's geometry.
        loop: the navigator's settings (planner, tracker, recovery, periods).
        global_map: the global costmap's geometry.
        center_xy: the global map's centre (default: halfway from the frame's origin, where the
            robot started, to the goal).
        seed: the planner's and the tracker's seed.
        local_costmap: the costmap fused in place of each new local one (default: ARTE's own).

    Attributes:
        gmap: the global costmap.
        navigator: the navigator, once `start` or `step` ran (else None).
        stats: RunningStats of the "fuse" stage (ms, the transform `local_costmap` included).
    """

    def __init__(
        self,
        goal_xy: tuple[float, float],
        robot: RobotGeometry,
        loop: LoopConfig | None = None,
        global_map: GlobalMapConfig | None = None,
        center_xy: tuple[float, float] | None = None,
        seed: int = 0,
        local_costmap: LocalCostmap | None = None,
    ) -> None:
        self.goal_xy = (float(goal_xy[0]), float(goal_xy[1]))
        self.robot = robot
        self.loop = loop or LoopConfig()
        self.seed = seed
        self.local_costmap = local_costmap
        centre = center_xy if center_xy is not None else (0.5 * goal_xy[0], 0.5 * goal_xy[1])
        self.gmap = GlobalCostmap(global_map, center_xy=centre)
        self.navigator: Navigator | None = None
        self.stats = {"fuse": RunningStats()}

    def take(self, arte: Arte, result: CycleResult) -> bool:
        """Fuse `arte`'s local costmap if the cycle that gave `result` refreshed it (through
        `local_costmap` if set). Returns whether it fused."""
        if not result.costmap_updated or arte.costmap is None:
            return False
        t0 = time.perf_counter()
        cm = arte.costmap
        self.fuse(cm if self.local_costmap is None else self.local_costmap(cm))
        self.stats["fuse"].add((time.perf_counter() - t0) * 1e3)
        return True

    def fuse(self, local: Costmap) -> int:
        """Fuse one local costmap into the global one; the navigator takes it at its next
        period. Returns the cells changed."""
        if self.navigator is not None:
            return self.navigator.fuse(local)
        return self.gmap.fuse(local)

    def fuse_prior(self, prior: Costmap) -> int:
        """Fuse a costmap of the map kept from an earlier tour (`runners.prior_map`) through
        `local_costmap` if set, as a local costmap is: where the drive sees a cell at least as
        well, its own view wins. Returns the cells changed."""
        return self.fuse(prior if self.local_costmap is None else self.local_costmap(prior))

    def start(self) -> Navigator:
        """The navigator, built now on the global costmap so far if it is not yet."""
        if self.navigator is None:
            self.navigator = Navigator(self.gmap, self.goal_xy, self.robot, self.loop, self.seed)
        return self.navigator

    def step(self, now_s: float, pose: tuple[float, float, float]) -> tuple[float, float]:
        """The tracker's command (v, omega) at time `now_s` with the robot at `pose` = (x, y,
        yaw); the planner replans and grows at its period (`replanned` says whether it did)."""
        return self.start().step(now_s, pose)

    def path(self) -> np.ndarray:
        """The planner's path now, (K, 2) from the robot to the goal ((0, 2) if none)."""
        if self.navigator is None:
            return np.zeros((0, 2))
        return self.navigator.path()

    @property
    def replanned(self) -> bool:
        """Whether the last `step` replanned."""
        return self.navigator is not None and self.navigator.replanned

    def counts(self) -> NavigatorCounts:
        """The navigator's counts so far (all zero before it started)."""
        return self.navigator.counts() if self.navigator is not None else NavigatorCounts()

    def costmap(self) -> Costmap:
        """The global costmap now (a copy)."""
        return self.gmap.costmap()
