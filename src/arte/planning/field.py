"""The cost functional every planner is scored on, and the planners' configuration.

A path's cost is ∫ (1 + w·c(s)) ds over its polyline: its length in metres, plus w metres per
metre driven on a fully costly cell. `CostField.from_costmap` makes the per-cell c, the one
objective that the planner (RRTx) and the tracker (MPPI) both read:

- the costmap's cost where known;
- unknown cells: the unknown rule (`PlannerConfig.unknown_quantile`): a high quantile of the
  known costs of the map, at least `unknown_floor`, rounded up to `UNKNOWN_STEP`; or the flat
  `unknown_cost`; invalid when `unknown_cost is None`;
- inflation, Nav2's inflation layer: invalid within `inscribed_radius_m` of a lethal cell
  (cell centre to cell centre), then exp(-cost_scaling_per_m · (d - inscribed_radius_m)) out
  to `inflation_radius_m`, the larger of it and the cell's own cost;
- invalid (inf) on lethal cells, outside the mission boundary (`boundary_xy`) and off the map.

`path_cost` is the one function that scores a path, for the planners, the tests and the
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
from arte.planning._field_kernels import (
    inside_polygon,
    lethal_distance,
    polyline_cost,
    segment_cost,
)

UNKNOWN_STEP = 0.05
"""The unknown rule's cost is rounded up to a multiple of this, so that it changes only now and
then as the map grows (each change re-costs every edge over unknown ground in RRTx)."""
UNKNOWN_MIN_KNOWN_CELLS = 100
"""Below this many known free cells the unknown rule falls back to the flat `unknown_cost`."""


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """The cost functional and the RRTx parameters (defaults for a 40 m map at 0.1 m).

    Attributes:
        weight: w in ∫ (1 + w·c) ds. 10: a metre on a fully costly cell (c = 1) costs 11 m of
            free ground, so the robot detours up to 11× the distance to stay on easy terrain,
            and a mid-cost cell (c = 0.5) 6×: cost dominates length, length still breaks ties
            and keeps paths short on uniform ground.
        unknown_cost: c of unknown cells, in [0, 1], when `unknown_quantile` is None or the
            map knows fewer than `UNKNOWN_MIN_KNOWN_CELLS` free cells; None makes unknown
            cells invalid (whatever the rule). 0.5: the middle of the cost scale.
        unknown_quantile: the unknown rule: unknown cells cost this quantile of the costs of
            the map's known, non-lethal cells (before inflation), at least `unknown_floor`,
            rounded up to `UNKNOWN_STEP`; None: the flat `unknown_cost`. 0.75: unseen ground
            is taken to be as costly as the costlier quarter of the ground seen, so the planner
            prefers typical known ground to it, yet crosses it rather than detour far over the
            costliest known ground (docs/planning.md measures it on the Table II maps).
        unknown_floor: least cost of unknown cells under the rule. 0.2: where all the ground
            seen is easy, a metre of unseen ground still costs 3 m of seen easy ground.
        inscribed_radius_m: cells whose centre lies within this distance of a lethal cell's
            centre are invalid (Nav2's inscribed cost): the body's clearance, shared by the
            planner and the tracker. 0.35: half the Husky's width (0.67 m) rounded up.
        inflation_radius_m: beyond the inscribed radius, out to this distance, the cost rises
            toward the obstacle (Nav2's inflation). 1.0: a body length; 0 or at most
            `inscribed_radius_m` turns the decay off.
        cost_scaling_per_m: the decay exp(-k (d - inscribed_radius_m)) (Nav2's
            cost_scaling_factor). 3.0 (Nav2's default): 1 at the inscribed radius, 0.74 at
            10 cm beyond, 0.14 at the inflation radius; paths keep to the middle of a gap.
        boundary_xy: the mission boundary, a polygon of (x, y) vertices in the costmap's frame
            (odometry, for the closed loop; `arte.runners.episode` converts the
            operator's world-frame polygon), or None. Cells not wholly inside (centre and
            corners) are invalid: no path leaves it.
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
    unknown_quantile: float | None = 0.75
    unknown_floor: float = 0.2
    inscribed_radius_m: float = 0.35
    inflation_radius_m: float = 1.0
    cost_scaling_per_m: float = 3.0
    boundary_xy: tuple[tuple[float, float], ...] | None = None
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
        check(
            "unknown_quantile",
            self.unknown_quantile is None
            or (math.isfinite(self.unknown_quantile) and 0.0 <= self.unknown_quantile <= 1.0),
        )
        check("unknown_floor", math.isfinite(self.unknown_floor) and 0 <= self.unknown_floor <= 1)
        for name in ("inscribed_radius_m", "inflation_radius_m", "cost_scaling_per_m"):
            v = getattr(self, name)
            check(name, isinstance(v, int | float) and math.isfinite(v) and v >= 0)
            check_number("PlannerConfig", name, v, lo=0, hi=100.0)
        if self.boundary_xy is not None:
            try:
                poly = np.asarray(self.boundary_xy, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ConfigError(
                    f"PlannerConfig.boundary_xy must be (x, y) vertices, got {self.boundary_xy!r}"
                ) from e
            if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
                raise ConfigError(
                    f"PlannerConfig.boundary_xy needs at least 3 (x, y) vertices, got {poly.shape}"
                )
            if not np.isfinite(poly).all() or np.abs(poly).max() > MAX_LENGTH_M:
                raise ConfigError(
                    f"PlannerConfig.boundary_xy must be finite within ±{MAX_LENGTH_M:g} m"
                )
            x, y = poly[:, 0], poly[:, 1]
            area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
            if not area > 0:
                raise ConfigError("PlannerConfig.boundary_xy encloses no area")
            # any sequence of (x, y) (lists, a numpy array) is kept as a tuple of float pairs,
            # so the config hashes, compares and writes to JSON as the tuple type says
            object.__setattr__(self, "boundary_xy", polygon_tuple(poly))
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
        cost: (H, W) float64 c in [0, 1], inf where invalid (lethal, inscribed, outside the
            boundary; unknown if not allowed).
        unit: (H, W) float64 1 + w·c, the integrand (inf where invalid).
        unknown_value: the c the unknown cells got (inf: invalid; nan: not from a costmap).
    """

    spec: GridSpec
    weight: float
    cost: F64
    unit: F64

    unknown_value: float = math.nan

    @classmethod
    def from_costmap(cls, costmap: Costmap, config: PlannerConfig | None = None) -> CostField:
        """c from a costmap (the module docstring): its cost, the unknown rule, the inflation
        around lethal cells, inf where lethal, inscribed or outside the boundary.

        The latest few fields are kept by the costmap object's identity and the config: the
        planner and the tracker asking for the same costmap get the same field, computed once.
        A `Costmap` is frozen; do not write into its arrays after asking for its field."""
        cfg = config or PlannerConfig()
        if not isinstance(costmap, Costmap):
            raise InputError(f"costmap must be a Costmap, got {type(costmap).__name__}")
        for cm, key, fld in _FIELDS:
            if cm is costmap and key == cfg:
                return fld
        fld = cls._build(costmap, cfg)
        _FIELDS.insert(0, (costmap, cfg, fld))
        del _FIELDS[_FIELDS_KEPT:]
        return fld

    @classmethod
    def _build(cls, costmap: Costmap, cfg: PlannerConfig) -> CostField:
        spec = costmap.spec
        c = costmap.cost.astype(np.float64)
        lethal = costmap.lethal
        unknown_c = unknown_cost(costmap, cfg)
        c[costmap.unknown] = unknown_c
        res = spec.resolution_m
        if lethal.any() and (cfg.inscribed_radius_m > 0 or cfg.inflation_radius_m > 0):
            reach_m = max(cfg.inscribed_radius_m, cfg.inflation_radius_m)
            d = lethal_distance(lethal, int(math.floor(reach_m / res + 1e-9))) * res
            near = np.isfinite(d)
            infl = np.zeros_like(c)
            infl[near] = np.exp(-cfg.cost_scaling_per_m * (d[near] - cfg.inscribed_radius_m))
            np.maximum(c, np.minimum(infl, 1.0), out=c)
            c[d <= cfg.inscribed_radius_m + 1e-9] = np.inf
        c[lethal] = np.inf
        if cfg.boundary_xy is not None:
            c[~boundary_mask(spec, cfg.boundary_xy)] = np.inf
        return cls(spec, cfg.weight, c, 1.0 + cfg.weight * c, unknown_c)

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


_FIELDS: list[tuple[Costmap, PlannerConfig, CostField]] = []
_FIELDS_KEPT = 2
_MASKS: dict[tuple[GridSpec, tuple[tuple[float, float], ...]], npt.NDArray[np.bool_]] = {}


def unknown_cost(costmap: Costmap, config: PlannerConfig) -> float:
    """The c of the costmap's unknown cells under `config`'s rule (inf: invalid)."""
    if config.unknown_cost is None:
        return math.inf
    if config.unknown_quantile is None:
        return float(config.unknown_cost)
    known = costmap.cost[~costmap.unknown & ~costmap.lethal]
    if known.size < UNKNOWN_MIN_KNOWN_CELLS:
        return float(config.unknown_cost)
    q = float(np.quantile(known, config.unknown_quantile))
    q = math.ceil(q / UNKNOWN_STEP - 1e-6) * UNKNOWN_STEP
    return float(min(1.0, max(config.unknown_floor, q)))


def polygon_tuple(poly: npt.ArrayLike) -> tuple[tuple[float, float], ...]:
    """An (M, 2) polygon as a tuple of (x, y) float pairs."""
    return tuple((float(x), float(y)) for x, y in np.asarray(poly, dtype=np.float64))


def boundary_mask(
    spec: GridSpec, polygon: tuple[tuple[float, float], ...]
) -> npt.NDArray[np.bool_]:
    """(H, W) bool: the cells wholly inside `polygon` (centre and four corners inside); kept
    per grid and polygon (read-only)."""
    key = (spec, tuple((float(x), float(y)) for x, y in polygon))
    mask = _MASKS.get(key)
    if mask is None:
        poly = np.asarray(key[1], dtype=np.float64)
        h, w = spec.shape
        res = spec.resolution_m
        ox, oy = spec.origin_xy
        # corner grid (H + 1, W + 1), then the centres
        cx = ox + np.arange(w + 1) * res
        cy = oy + np.arange(h + 1) * res
        gx, gy = np.meshgrid(cx, cy)
        corners = inside_polygon(gx.ravel(), gy.ravel(), poly).reshape(h + 1, w + 1)
        mx, my = np.meshgrid(cx[:-1] + 0.5 * res, cy[:-1] + 0.5 * res)
        mask = inside_polygon(mx.ravel(), my.ravel(), poly).reshape(h, w)
        mask &= corners[:-1, :-1] & corners[1:, :-1] & corners[:-1, 1:] & corners[1:, 1:]
        mask.setflags(write=False)
        if len(_MASKS) >= 8:
            _MASKS.clear()
        _MASKS[key] = mask
    return mask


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
