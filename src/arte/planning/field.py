"""The cost functional every planner is scored on, and the planners' configuration.

A path's cost is ∫ (1 + w·c(s)) ds over its polyline: its length in metres, plus w metres per
metre driven on a fully costly cell. c is the costmap's per-cell cost, `unknown_cost` on unknown
cells, and invalid (inf) on lethal cells, on unknown cells when `unknown_cost is None`, and off the
map. `path_cost` is the one function that scores a path, for the planners, the tests and the
benchmark alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.limits import MAX_LENGTH_M, check_number
from arte.core.types import F64, GridSpec
from arte.planning._field_kernels import polyline_cost, segment_cost


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """The cost functional and the RRTx parameters (defaults for a 40 m map at 0.1 m).

    Attributes:
        weight: w in ∫ (1 + w·c) ds. 10: a metre on a fully costly cell (c = 1) costs 11 m of
            free ground, so the robot detours up to 11× the distance to stay on easy terrain,
            and a mid-cost cell (c = 0.5) 6×: cost dominates length, length still breaks ties
            and keeps paths short on uniform ground.
        unknown_cost: c of unknown cells, in [0, 1], or None to make unknown cells invalid.
            0.5: the middle of the cost scale, as no observation says nothing either way; the
            planner crosses unknown ground rather than detour far on known costly ground, and
            prefers known easy ground to it.
        steer_m: RRTx's δ: the longest edge, and the cap of the shrinking ball radius (metres).
            2 m: 20 cells, long enough to cross the map's cost blobs in few edges early on,
            short enough that the ball soon shrinks below it.
        gamma_scale: γ = gamma_scale × the paper's lower bound sqrt(3 μ(X_free) / π) (for
            asymptotic optimality in 2-d, γ must exceed that bound); the ball then holds about
            3·gamma_scale²·log n nodes.
        epsilon: ε of ε-consistency: a node is rewired when g − lmc > ε (cost units, metres).
        robot_bias: probability that a sample is the robot's position (the tree grows from the
            goal; this connects it to the robot).
        informed_fraction: once a path exists, this fraction of the samples is drawn
            uniformly in the ellipse of points x whose straight detour robot → x → goal is
            shorter than the best cost (the cost is at least the length, so no better path
            leaves it); the rest stay uniform over the map, as in the paper. 0.5: informed
            sampling alone stops growing the graph anywhere else, and after a cost rise on the
            path the alternatives it needs would have no nodes.
        robot_radius_m: how far from the robot `set_robot` looks for the tree node to enter
            (the best neighbour: least segment cost + that node's cost-to-goal).
    """

    weight: float = 10.0
    unknown_cost: float | None = 0.5
    steer_m: float = 2.0
    gamma_scale: float = 1.0
    epsilon: float = 1e-6
    robot_bias: float = 0.02
    informed_fraction: float = 0.5
    robot_radius_m: float = 2.0

    def __post_init__(self) -> None:
        def check(name: str, ok: bool) -> None:
            if not ok:
                raise ConfigError(f"PlannerConfig.{name} out of range: {getattr(self, name)!r}")

        check("weight", math.isfinite(self.weight) and self.weight >= 0)
        check(
            "unknown_cost",
            self.unknown_cost is None
            or (math.isfinite(self.unknown_cost) and 0.0 <= self.unknown_cost <= 1.0),
        )
        check("steer_m", math.isfinite(self.steer_m) and self.steer_m > 0)
        check("gamma_scale", math.isfinite(self.gamma_scale) and self.gamma_scale > 0)
        check("epsilon", math.isfinite(self.epsilon) and self.epsilon >= 0)
        check("robot_bias", 0.0 <= self.robot_bias < 1.0)
        check("informed_fraction", 0.0 <= self.informed_fraction <= 1.0)
        check("robot_radius_m", math.isfinite(self.robot_radius_m) and self.robot_radius_m > 0)
        # Limits (docs/settings.md): lengths at most 10 km, weight and gamma_scale at most 1e6
        owner = "PlannerConfig"
        check_number(owner, "weight", self.weight, lo=0, hi=1e6)
        check_number(owner, "gamma_scale", self.gamma_scale, lo=0, lo_open=True, hi=1e6)
        check_number(owner, "epsilon", self.epsilon, lo=0, hi=1e6)
        check_number(owner, "robot_bias", self.robot_bias, lo=0, hi=1.0)
        check_number(owner, "informed_fraction", self.informed_fraction, lo=0, hi=1.0)
        for name in ("steer_m", "robot_radius_m"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=MAX_LENGTH_M)


@dataclass(frozen=True, slots=True)
class CostField:
    """The per-cell cost a planner integrates.

    Attributes:
        spec: the costmap's grid.
        weight: w of the functional.
        cost: (H, W) float64 c in [0, 1], inf where invalid (lethal; unknown if not allowed).
        unit: (H, W) float64 1 + w·c, the integrand (inf where invalid).
    """

    spec: GridSpec
    weight: float
    cost: F64
    unit: F64

    @classmethod
    def from_costmap(cls, costmap: Costmap, config: PlannerConfig | None = None) -> CostField:
        """c from a costmap: its cost, `unknown_cost` where unknown (or inf), inf where lethal."""
        cfg = config or PlannerConfig()
        if not isinstance(costmap, Costmap):
            raise InputError(f"costmap must be a Costmap, got {type(costmap).__name__}")
        c = costmap.cost.astype(np.float64)
        if cfg.unknown_cost is None:
            c[costmap.unknown] = np.inf
        else:
            c[costmap.unknown] = cfg.unknown_cost
        c[costmap.lethal] = np.inf
        return cls(costmap.spec, cfg.weight, c, 1.0 + cfg.weight * c)

    def valid_at(self, xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(N,) whether each world point (x, y) lies on a valid cell of the map."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rc = self.spec.world_to_index(pts)
        inside = self.spec.contains(rc)
        out = np.zeros(pts.shape[0], np.bool_)
        out[inside] = np.isfinite(self.cost[rc[inside, 0], rc[inside, 1]])
        return out

    def check_point(self, name: str, xy: npt.ArrayLike) -> tuple[float, float]:
        """(x, y) as floats; InputError if it is off the map or on an invalid cell."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1)
        if pts.shape != (2,) or not np.isfinite(pts).all():
            raise InputError(f"{name} must be two finite floats (x, y), got {xy!r}")
        x, y = float(pts[0]), float(pts[1])
        rc = self.spec.world_to_index(pts)
        if not self.spec.contains(rc)[0]:
            (x0, y0), (w, h) = self.spec.origin_xy, self.spec.size_m
            raise InputError(
                f"{name} ({x:.3f}, {y:.3f}) is outside the map "
                f"[{x0:.3f}, {x0 + w:.3f}] × [{y0:.3f}, {y0 + h:.3f}]"
            )
        r, c = int(rc[0, 0]), int(rc[0, 1])
        if not np.isfinite(self.cost[r, c]):
            raise InputError(
                f"{name} ({x:.3f}, {y:.3f}) is on an invalid cell (row {r}, col {c}: lethal, "
                "or unknown with unknown_cost=None)"
            )
        return x, y

    def segment_cost(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        """∫ (1 + w·c) ds along the segment a -> b (inf if invalid or off the map)."""
        ox, oy = self.spec.origin_xy
        return float(
            segment_cost(self.unit, ox, oy, self.spec.resolution_m, a[0], a[1], b[0], b[1])
        )


def path_cost(field: CostField, polyline: npt.ArrayLike) -> float:
    """∫ (1 + w·c(s)) ds over the (N, 2) world polyline; inf if empty, off the map or invalid.

    Every cell a segment crosses contributes its exact length (the limit of sampling c at the
    nearest cell every ≤ res/2; here no clipped cell is missed): on uniform c the cost is the
    length × (1 + w·c)."""
    pts = np.ascontiguousarray(np.asarray(polyline, dtype=np.float64))
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"polyline must have shape (N, 2), got {pts.shape}")
    ox, oy = field.spec.origin_xy
    return float(polyline_cost(field.unit, ox, oy, field.spec.resolution_m, pts))
