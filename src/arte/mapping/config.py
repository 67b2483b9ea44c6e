"""Configuration of the LiDAR grid map and of the nature cost C_n."""

from __future__ import annotations

import math
from dataclasses import dataclass

from arte.core.errors import ConfigError
from arte.core.limits import MAX_LENGTH_M, MAX_MEMORY_BYTES, check_int, check_memory, check_number

GRID_BYTES_PER_CELL = (
    2 * 10 * 8 + 4 + 1 + 1 + 5 * 4 + 8 * 4 + 1 + 4 * 4 + 8 + 3 * 4 + 1 + 6 * 8 + 2 * 4 + 2
)
"""Memory of one grid map cell: the point moments and the ground window's moments (10
float64 each), the highest z (float32), two uint8 flags, five stored float32 layers, and the
logical copy `layers()` hands out (eight float32 layers, the plane fit's two among them, and
the known mask); the plane fit's stored state (six float64 row sums, two float32 layers, two
uint8 flags; for one window: a roughness window other than the slope's is fitted whole); the
constraint evidence (four float32 counters, the last scan's id as int64) and its logical copy
(three float32 layers and the traversed mask)."""

CONSTRAINT_RULES = ("evidence", "height")
"""`GridMapConfig.constraint`: the evidence rule (default) or the height rule."""

CN_RULES = ("planefit", "cell")
"""`GridMapConfig.cn`: slope and roughness of C_n from plane fits over wheel-scale windows of
the elevation (default), or from the points of one cell (the cell's z spread, a 3 x 3 PCA)."""


@dataclass(frozen=True, slots=True)
class GridMapConfig:
    """Geometry, input filtering and cost normalisers of the rolling grid map.

    Attributes:
        size_m: side of the square map, metres (default 20 m: 400 cells at 0.05 m).
        resolution_m: cell side, metres.
        z_below_robot_m: points lower than robot z minus this are dropped as implausible
            (holes, multipath); metres.
        z_above_robot_m: points higher than robot z plus this are dropped (canopy, birds, glitches);
            metres.
        min_points_slope: fewest points in a 3 x 3 neighbourhood for a PCA normal; fewer -> no slope.
        ground_radius_m: half-side of the window whose lowest elevation is the local ground
            estimate (a morphological erosion of the elevation layer); metres.
        h_max_m: height above local ground at which the height cost saturates at 1; metres.
            On a plane tilted by theta the erosion reads tan(theta) * ground_radius_m as height:
            the default radius keeps that below h_max_m / 3 up to about 30 degrees.
        slope_max_rad: slope at which the slope cost saturates at 1; radians.
        r_max_m: roughness at which the roughness cost saturates at 1; metres.
        cn: how C_n's slope and roughness are computed (`CN_RULES`). "planefit" (default): a
            least-squares plane through the elevations of the known cells in a square window
            around each cell, as grid_map's surface-normal and roughness filters do: the
            slope is its normal's angle from vertical, the roughness the RMS of the
            elevations about it. "cell": the previous channels, a 3 x 3 PCA normal of the
            points and the std of z inside one 5 cm cell (the latter measures the LiDAR's
            range noise more than the ground: docs/arte.md, "What can be learned").
        slope_window_m: side of the plane-fit window of the slope channel; metres (the odd
            number of cells nearest to it, at least 3).
        roughness_window_m: side of the plane-fit window of the roughness channel; metres.
        plane_min_known: the fewest known cells, as a fraction of a plane-fit window, for a
            fit (fewer: no slope or roughness, the channel is 0 and the cell counts as known).
        lethal_height_m: height above local ground beyond which a cell is lethal in the
            constraint map (paper Sec. IV-D); metres. Husky's ground clearance is 0.13 m and its
            wheels climb about 0.2 m, so 0.25 m stops it in front of what it cannot cross.
        solid_max_roughness_m: a tall cell is lethal only if it looks solid: the std of z in the
            cell at most this (metres). LiDAR returns from grass and bushes scatter through the
            canopy, a rock's or a wall's lie on its surface (the spreads measured in the
            simulator: docs/arte.md, "Why the loop's defaults"). `math.inf` gives the paper's
            height-only rule.
        solid_max_slope_rad: and its 3 x 3 PCA normal at most this far from vertical (radians):
            points scattered in a canopy give a near-horizontal normal, a rock's dome a steep
            but not horizontal one. `math.inf` switches the test off.
        solid_min_points: and at least this many returns, enough to judge its spread: a cell
            with one or two returns has a roughness of 0 whatever it is, so far cells at the
            edge of the view (where a 16-beam LiDAR puts one or two returns in a cell) read as
            solid, and such a fringe can close a wall across the map ahead of the robot
            (docs/arte.md, "Why the loop's defaults"). A cell gathers returns as the robot comes
            closer, and the planner replans every 0.5 s; 1 gives the old rule.
        constraint: which rule makes a cell lethal. "height" is the height rule above (tall
            and solid-looking: with the solid tests at inf and `solid_min_points` 1, the
            paper's Sec. IV-D rule). "evidence" (default) also asks the rays and the robot
            (docs/constraint_map.md): a tall solid cell is lethal only if (a) the rays do not
            pass through its column below its top (free space: vegetation lets rays through,
            a rock does not), (b) it is confirmed by `confirm_min_returns` returns from within
            `confirm_range_m` or by returns in `confirm_min_scans` scans (a sparse far return
            is weak evidence), and (c) the robot's body has not driven over it, unless
            `traversed_min_returns` near returns since then say otherwise.
        ray_stride: every `ray_stride`-th return of a scan is traced for free space (a 2-D
            DDA walk from the LiDAR to the return); each traced ray counts `ray_stride`.
        ray_end_skip_m: the last part of a ray, this far (horizontally) from its return, gives
            no free-space evidence: the return's own surface lies there; metres.
        ray_top_margin_m: a ray passes through a cell's column when it runs at least this far
            below the highest return of the cell; metres.
        permeable_fraction: a cell is permeable (not lethal) when the rays passing below the
            tops of the cells within `permeable_radius_m` make at least this fraction of
            their rays (passes / (passes + returns)), and there is at least one.
        permeable_radius_m: half-side of that window, metres (0.1 m: 5 x 5 cells, the size
            of a tuft of foliage; a ray seldom crosses a tuft's own cells below their tops,
            but often its neighbours').
        confirm_range_m: returns from within this range of the LiDAR confirm a cell; metres.
        confirm_min_returns: near returns that confirm a cell.
        confirm_min_scans: or scans with a return in the cell that confirm it (from any range).
        traversed_min_returns: near returns, counted from the last time the robot's footprint
            covered a cell, that make a driven-over cell lethal again (strong new evidence).

    Limits (docs/settings.md): the layers of `cells`² cells (`GRID_BYTES_PER_CELL` each) must
    fit in `arte.core.limits.MAX_MEMORY_BYTES` (4 GiB: 3698 cells a side, 184.9 m at 0.05 m);
    resolution at most 10 m; the z bands, heights and the ground radius at most 1 km;
    slopes at most pi/2 (or inf where allowed); point counts at most 10**6; the evidence
    settings: strides and counts 1 to 10**6, `permeable_fraction` in (0, 1],
    `permeable_radius_m` at most 10 m, the ray margins at most 1 km, `confirm_range_m` at most
    `MAX_LENGTH_M`.
    """

    size_m: float = 20.0
    resolution_m: float = 0.05
    z_below_robot_m: float = 4.0
    z_above_robot_m: float = 4.0
    min_points_slope: int = 4
    ground_radius_m: float = 0.5
    h_max_m: float = 0.4
    slope_max_rad: float = math.radians(35.0)
    r_max_m: float = 0.05
    cn: str = "planefit"
    slope_window_m: float = 0.25
    roughness_window_m: float = 0.25
    plane_min_known: float = 0.5
    lethal_height_m: float = 0.25
    solid_max_roughness_m: float = 0.04
    solid_max_slope_rad: float = math.radians(75.0)
    solid_min_points: int = 3
    constraint: str = "evidence"
    ray_stride: int = 4
    ray_end_skip_m: float = 0.05
    ray_top_margin_m: float = 0.05
    permeable_fraction: float = 0.01
    permeable_radius_m: float = 0.1
    confirm_range_m: float = 6.0
    confirm_min_returns: int = 3
    confirm_min_scans: int = 20
    traversed_min_returns: int = 30

    def __post_init__(self) -> None:
        positive = {
            "size_m": self.size_m,
            "resolution_m": self.resolution_m,
            "z_below_robot_m": self.z_below_robot_m,
            "z_above_robot_m": self.z_above_robot_m,
            "h_max_m": self.h_max_m,
            "slope_max_rad": self.slope_max_rad,
            "r_max_m": self.r_max_m,
            "lethal_height_m": self.lethal_height_m,
        }
        for name, value in (
            ("solid_max_roughness_m", self.solid_max_roughness_m),
            ("solid_max_slope_rad", self.solid_max_slope_rad),
        ):
            if not (isinstance(value, int | float) and not math.isnan(value) and value > 0):
                raise ConfigError(
                    f"GridMapConfig.{name} must be a number > 0 (math.inf: no test), got {value!r}"
                )
        for name, value in positive.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"GridMapConfig.{name} must be a finite number > 0, got {value!r}"
                )
        if self.ground_radius_m < 0 or not math.isfinite(self.ground_radius_m):
            raise ConfigError(
                f"GridMapConfig.ground_radius_m must be >= 0, got {self.ground_radius_m!r}"
            )
        if not (isinstance(self.solid_min_points, int) and self.solid_min_points >= 1):
            raise ConfigError(
                f"GridMapConfig.solid_min_points must be an integer >= 1, got "
                f"{self.solid_min_points!r}"
            )
        if self.constraint not in CONSTRAINT_RULES:
            raise ConfigError(
                f"GridMapConfig.constraint must be one of {CONSTRAINT_RULES}, got "
                f"{self.constraint!r}"
            )
        if self.cn not in CN_RULES:
            raise ConfigError(f"GridMapConfig.cn must be one of {CN_RULES}, got {self.cn!r}")
        for name in ("slope_window_m", "roughness_window_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"GridMapConfig.{name} must be a finite number > 0, got {v!r}")
        if self.min_points_slope < 3:
            raise ConfigError(
                f"GridMapConfig.min_points_slope must be >= 3 (a plane needs 3 points), "
                f"got {self.min_points_slope!r}"
            )
        if self.size_m / self.resolution_m < 3:
            raise ConfigError(
                f"GridMapConfig: size_m / resolution_m must give at least 3 cells, got "
                f"{self.size_m} / {self.resolution_m}"
            )
        self._check_bounds()

    def _check_bounds(self) -> None:
        """Upper bounds (the class docstring's Limits); the memory before any allocation."""
        owner = "GridMapConfig"
        n = self.size_m / self.resolution_m
        most = math.isqrt(MAX_MEMORY_BYTES // GRID_BYTES_PER_CELL)
        check_memory(
            owner,
            "size_m",
            self.size_m,
            self.estimated_bytes,
            f"the grid map layers ({n:.0f} x {n:.0f} cells at resolution_m={self.resolution_m:g})",
            hint=f"max {most * self.resolution_m:.4g} m at {self.resolution_m:g} m",
        )
        check_number(owner, "size_m", self.size_m, lo=0, lo_open=True, hi=MAX_LENGTH_M, unit="m")
        check_number(owner, "resolution_m", self.resolution_m, lo=0, lo_open=True, hi=10.0)
        for name in ("z_below_robot_m", "z_above_robot_m", "h_max_m", "r_max_m"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=1000.0)
        check_number(owner, "lethal_height_m", self.lethal_height_m, lo=0, lo_open=True, hi=1000.0)
        check_number(owner, "ground_radius_m", self.ground_radius_m, lo=0, hi=1000.0)
        check_number(owner, "slope_max_rad", self.slope_max_rad, lo=0, lo_open=True, hi=math.pi / 2)
        check_number(owner, "solid_max_roughness_m", self.solid_max_roughness_m, lo=0,
                     lo_open=True, hi=1000.0, inf_ok=True)  # fmt: skip
        check_number(owner, "solid_max_slope_rad", self.solid_max_slope_rad, lo=0,
                     lo_open=True, hi=math.pi / 2, inf_ok=True)  # fmt: skip
        check_int(owner, "min_points_slope", self.min_points_slope, 3, 10**6)
        for name in ("slope_window_m", "roughness_window_m"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=10.0, unit="m")
        check_number(owner, "plane_min_known", self.plane_min_known, lo=0, lo_open=True, hi=1.0)
        check_int(owner, "solid_min_points", self.solid_min_points, 1, 10**6)
        check_int(owner, "ray_stride", self.ray_stride, 1, 10**6)
        check_number(owner, "ray_end_skip_m", self.ray_end_skip_m, lo=0, hi=1000.0)
        check_number(owner, "ray_top_margin_m", self.ray_top_margin_m, lo=0, hi=1000.0)
        check_number(owner, "permeable_fraction", self.permeable_fraction, lo=0, lo_open=True,
                     hi=1.0)  # fmt: skip
        check_number(owner, "permeable_radius_m", self.permeable_radius_m, lo=0, hi=10.0)
        check_number(owner, "confirm_range_m", self.confirm_range_m, lo=0, hi=MAX_LENGTH_M)
        for name in ("confirm_min_returns", "confirm_min_scans", "traversed_min_returns"):
            check_int(owner, name, getattr(self, name), 1, 10**6)

    @property
    def estimated_bytes(self) -> float:
        """Memory the map's layers need (`cells`² x `GRID_BYTES_PER_CELL`), in bytes."""
        n = self.size_m / self.resolution_m
        return n * n * GRID_BYTES_PER_CELL

    @property
    def cells(self) -> int:
        """Cells per side."""
        return int(round(self.size_m / self.resolution_m))

    @property
    def permeable_radius_cells(self) -> int:
        """Half-side of the permeability window in cells."""
        return int(round(self.permeable_radius_m / self.resolution_m))

    def plane_fit_radius(self, window_m: float) -> int:
        """Half-side in cells of a plane-fit window of side `window_m`: the window is the odd
        number of cells nearest to it, at least 3 (0.25 m: 5 cells at 0.05 m, 3 at 0.1 m)."""
        return max(1, int(math.floor((window_m / self.resolution_m - 1.0) / 2.0 + 0.5)))

    def plane_fit_min_cells(self, window_m: float) -> int:
        """The fewest known cells of a plane-fit window of side `window_m` (at least 3)."""
        side = 2 * self.plane_fit_radius(window_m) + 1
        return max(3, int(math.ceil(self.plane_min_known * side * side)))

    @property
    def ground_radius_cells(self) -> int:
        """Half-side of the ground window in cells."""
        return int(round(self.ground_radius_m / self.resolution_m))
