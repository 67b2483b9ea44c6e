"""The Oracle costmap: the same planner and tracker on the simulator's true felt cost.

Table II's Oracle row bounds what any learned costmap can reach. It drives with ARTE's own map
(the LiDAR's constraint map decides what is lethal, as for every method), but the cost of a cell
is the felt cost of its terrain class, measured in the simulator (`runners.truth.cached_oracle`:
each class of the mission area probed at `PER_CLASS` places, its median felt cost); on the
trial's C_r bins (class / (K - 1), `evaluate.truth_levels`) that is the Oracle's cost,
everywhere on the terrain: the Oracle knows the cost of cells it has not seen (it is a bound).

Why classes and not a grid of probes: the route choice of Table II is between bands of different
terrain (the road, the detours); a class value carries exactly that, and 16 probes a class (about
100 per world, 30 s) measure it to a few per cent, where a 0.5 m probe grid over the mission area
would take 1,300 probes per world. What the class value leaves out (the meso-relief's variation
inside a class, hidden stones) is the part a route choice averages over.

The truth can be of either condition of the world (`cached_oracle(..., condition=...)`): the
Oracle's is probed in the online world it drives; the Offline Oracle's in the offline world of
the same env and seed (the same terrain layout and classes, other physical parameters), and it
drives the online world with it: the best a model that never learns online can do, so that
Offline Oracle − Oracle is what adapting can win. Either way a cell takes the truth's value of
the class the driven world has there.

`OracleCost.costmap` is what the closed loop fuses in place of ARTE's local costmap
(`navigate(..., local_costmap=oracle.costmap)`), and what Table II scores as the Oracle's final
costmap. Ground truth never feeds a learner: the Oracles are rows of the study, not part of
`Arte`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError
from arte.runners.truth import OracleTruth, terrain_classes, truth_levels
from arte.supervision.cost import CostBins

if TYPE_CHECKING:
    from arte.sim.world import SimWorld


class OracleCost:
    """The Oracle's cost of a costmap's cells.

    Args:
        truth: the class felt costs of the world (the Oracle) or of its offline condition (the
            Offline Oracle): the same terrain grid.
        bins: the trial's C_r bins (the class scale every method's costmap is on).
        world: the simulated world driven: its terrain (the class of a place) and the odometry
            frame's pose in it now (`odom_to_world`, with the drift so far), as the scoring
            uses them; the loop never sees either.
    """

    def __init__(self, truth: OracleTruth, bins: CostBins, world: SimWorld) -> None:
        self._terrain = world.terrain
        self._world = world
        classes = terrain_classes(world.terrain)
        if classes.shape != truth.classes.shape:
            raise ConfigError(
                f"the Oracle's truth covers a {truth.classes.shape} terrain grid, the world "
                f"{world.name!r} a {classes.shape} one: not the same layout"
            )
        # the driven world's classes (a class the truth never saw takes its probed median)
        truth = dataclasses.replace(truth, classes=classes)
        felt = truth.class_felt()
        ids = np.array(sorted(felt), np.int64)
        levels = truth_levels(np.array([felt[int(i)] for i in ids]), bins)
        levels = np.where(np.isfinite(levels), levels, 1.0)
        lut = np.zeros(int(truth.classes.max()) + 1, np.float32)
        lut[ids] = levels
        self._lut = lut
        self._classes = truth.classes

    def costmap(self, cm: Costmap) -> Costmap:
        """`cm` (odometry frame) with the Oracle's cost in every cell on the terrain (known,
        no uncertainty), read through the world's odom -> world transform now; lethal kept."""
        gx, gy = cm.spec.cell_centers()
        pts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        w = self._world.odom_to_world().transform_points(pts)
        hx, hy = self._terrain.half_extent_m
        on = (np.abs(w[:, 0]) <= hx) & (np.abs(w[:, 1]) <= hy)
        r, c = self._terrain.nearest_index(w[:, 0], w[:, 1])
        cost = self._lut[self._classes[r, c]].reshape(gx.shape)
        on = on.reshape(gx.shape)
        cost = np.where(on, cost, cm.cost).astype(np.float32)
        unknown = cm.unknown & ~on
        return Costmap(cm.spec, cost, np.zeros_like(cm.uncertainty), cm.lethal.copy(), unknown)


__all__ = ["OracleCost"]
