"""Seeded terrain generator: heights, ground types, rocks, vegetation and hidden stones.

Two surfaces are generated from the same seed:

- the *collision* surface (`Terrain.height`), which the wheels touch: hills, visible bumps and
  rocks, plus micro-roughness and stones hidden under vegetation;
- the *visible* surface (`Terrain.smooth_height`), which the LiDAR sees: the same hills, bumps
  and rocks without the micro-roughness and without the hidden stones.

The difference is deliberate: it models features a 16-beam LiDAR cannot resolve (micro-roughness
of a few centimetres, about the range noise, with a wavelength far below the beam spacing on the
ground; stones under a vegetation canopy). They shape what the robot feels but not what it sees.

Grids: node (row, col) lies at x = -W/2 + col * resolution, y = -H/2 + row * resolution
(row follows y, col follows x, as everywhere in ARTE); `Terrain.spec` is the GridSpec whose cell
centres are these nodes.

Random streams are split per component (hills, bumps, micro, each patch, each rock field, each
vegetation type), so changing one physical parameter (as the online conditions do) leaves the
geometry of everything else as it was.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from arte.core.errors import ConfigError, InputError
from arte.core.types import GridSpec

F32 = npt.NDArray[np.float32]
XY = tuple[float, float]

MAX_MICRO_M = 0.03
"""Largest micro-roughness std the roughness field may make (env1's wet road): at 5 cm the
robot got stuck in the pits of a 0.25 m-wavelength surface (measured)."""
TUFTS_PER_M2 = 4.0
"""LiDAR tufts per m^2 of vegetation at density 1 (each an octahedron)."""
TUFT_HALF_SIZE_M = (0.12, 0.28)
"""Range of the tufts' half-sizes. Few large tufts rather than many small ones: the cost of
MuJoCo's ray casts grows with the number of tufts (measured: about 1.4 ms per 1000 tufts for a
16 x 1024 scan)."""
TUFT_FULL_HEIGHT_M = 0.5
"""A canopy at least this high gets tufts of `TUFT_HALF_SIZE_M`; a lower one (grass, trampled
stems) gets them scaled by height / this, and 1 / scale^2 as many, so the cover is the same and
no tuft rises far above the canopy it belongs to (`tuft_shape`)."""


def tuft_shape(height_m: float) -> tuple[float, tuple[float, float]]:
    """(tufts per m^2 at density 1, half-size range) of a canopy `height_m` high: a canopy of
    `TUFT_FULL_HEIGHT_M` or more is a few large tufts; a lower one, as many smaller ones as
    keep its cover (scale at least 0.2, so a mown lawn does not become a million tufts)."""
    k = min(1.0, max(0.2, height_m / TUFT_FULL_HEIGHT_M))
    return TUFTS_PER_M2 / (k * k), (TUFT_HALF_SIZE_M[0] * k, TUFT_HALF_SIZE_M[1] * k)


# Random stream identifiers (fixed, so that the streams do not depend on the order of use).
(
    _S_HILLS, _S_BUMPS, _S_MICRO, _S_PATCH, _S_ROCKS, _S_VEG, _S_STONES, _S_CANOPY, _S_COBBLES,
    _S_ROUGH, _S_MESO,
) = range(11)  # fmt: skip


@dataclass(frozen=True, slots=True)
class GroundType:
    """A kind of ground: its contact parameters and its invisible micro-roughness.

    Attributes:
        name: identifier used by patches.
        friction: sliding friction coefficient.
        timeconst_s: MuJoCo contact time constant (solref[0]): larger is softer ground (the
            wheels sink in and bumps are damped). 0.02 s is hard soil; 0.06 s is mud.
        dampratio: MuJoCo contact damping ratio (solref[1]).
        solimp_width_m: penetration over which the contact impedance rises (solimp[2]); a wider
            zone makes the first centimetres of the ground softer.
        micro_roughness_m: standard deviation of the collision-only roughness (wavelength
            `TerrainParams.micro_wavelength_m`); not in the LiDAR's surface.
        cobbles_per_m2: visible stones (cobbles) per m^2 of this ground, in both surfaces: the
            wheels meet them and the LiDAR sees them (they raise height, slope and roughness).
        cobble_height_m: mean cobble height (each uniform in 0.6-1.4 x this); radius uniform
            in `cobble_radius_m`.
        meso_roughness_m: standard deviation of the *visible* roughness (wavelength
            `TerrainParams.meso_wavelength_m`, in both surfaces): what the LiDAR sees of how
            rough the ground is. Both it and `micro_roughness_m` are scaled by the terrain's
            roughness field, so ground that looks rougher feels rougher.
        cobble_fill: fraction of the cobbles' height filled with fines in the collision surface
            only (0: bare stones, 0.7: fines bed them in): a change of a centimetre or two
            between the stones, below what a 16-beam LiDAR resolves at its 2 cm range noise.
    """

    name: str
    friction: float = 0.9
    timeconst_s: float = 0.02
    dampratio: float = 1.0
    solimp_width_m: float = 0.001
    micro_roughness_m: float = 0.005
    cobbles_per_m2: float = 0.0
    cobble_height_m: float = 0.05
    cobble_radius_m: tuple[float, float] = (0.07, 0.15)
    cobble_fill: float = 0.0
    meso_roughness_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("GroundType.name must not be empty")
        for n in ("friction", "timeconst_s", "dampratio", "solimp_width_m"):
            v = float(getattr(self, n))
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"GroundType({self.name}).{n} must be > 0, got {v!r}")
        for n in ("micro_roughness_m", "cobbles_per_m2", "cobble_height_m", "meso_roughness_m"):
            v = float(getattr(self, n))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"GroundType({self.name}).{n} must be >= 0, got {v!r}")
        if not 0.0 <= self.cobble_fill <= 1.0:
            raise ConfigError(
                f"GroundType({self.name}).cobble_fill must be in [0, 1], got {self.cobble_fill}"
            )
        lo, hi = self.cobble_radius_m
        if not 0 < lo <= hi:
            raise ConfigError(
                f"GroundType({self.name}).cobble_radius_m must be 0 < lo <= hi, got {self.cobble_radius_m}"
            )


@dataclass(frozen=True, slots=True)
class VegetationType:
    """A kind of vegetation: seen by the LiDAR, not colliding, resisting and shaking the robot.

    Attributes:
        name: identifier used by patches.
        height_m: mean canopy height above the ground.
        density: 0..1; LiDAR tufts per m^2 are `density` times `tuft_shape(height_m)`'s (4 at
            0.5 m and above, more and smaller below); the forces scale with it.
        drag_nspm3: viscous drag per m^2 of chassis/wheel area inside the canopy, per (m/s) of
            speed (N s / m^3): F = -drag * density * area * v.
        vibration_npm2: stem-impact excitation per m^2 of engaged area, per (m/s) of speed
            (N s / m^3): the random force has std `vibration * density * area * |v|`.
        hidden_stones_per_m2: stones under the canopy (collision only) per m^2 of this
            vegetation.
        stone_height_m: mean height of those stones.
    """

    name: str
    height_m: float = 0.5
    density: float = 0.5
    drag_nspm3: float = 150.0
    vibration_npm2: float = 200.0
    hidden_stones_per_m2: float = 0.0
    stone_height_m: float = 0.06

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("VegetationType.name must not be empty")
        if not 0.0 <= self.density <= 1.0:
            raise ConfigError(
                f"VegetationType({self.name}).density must be in [0, 1], got {self.density}"
            )
        for n in (
            "height_m",
            "drag_nspm3",
            "vibration_npm2",
            "hidden_stones_per_m2",
            "stone_height_m",
        ):
            v = float(getattr(self, n))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"VegetationType({self.name}).{n} must be >= 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class Patch:
    """Paints a ground type and/or a vegetation type over a rectangle, in order.

    Attributes:
        region: (x0, y0, x1, y1) in metres.
        ground: name of a GroundType, or None to leave the ground as it is.
        vegetation: name of a VegetationType, "" to clear vegetation, None to leave it.
        coverage: fraction of the rectangle covered, as random blobs (1.0: all of it).
        blob_radius_m: typical blob size when coverage < 1.
    """

    region: tuple[float, float, float, float]
    ground: str | None = None
    vegetation: str | None = None
    coverage: float = 1.0
    blob_radius_m: float = 1.5

    def __post_init__(self) -> None:
        x0, y0, x1, y1 = self.region
        if not (x1 > x0 and y1 > y0):
            raise ConfigError(
                f"Patch.region must be (x0, y0, x1, y1) with x1 > x0, y1 > y0, got {self.region}"
            )
        if not 0.0 < self.coverage <= 1.0:
            raise ConfigError(f"Patch.coverage must be in (0, 1], got {self.coverage}")


@dataclass(frozen=True, slots=True)
class Rock:
    """One rock: an irregular dome of `radius_m` and `height_m` above the ground at (x, y)."""

    x: float
    y: float
    radius_m: float
    height_m: float


@dataclass(frozen=True, slots=True)
class RockField:
    """`count` rocks placed at random in `region`, sizes uniform in the given ranges.

    `on_trails`: the field ignores `TerrainParams.keep_clear` (small stones lie on trails too;
    large rocks are kept off them so that every route stays drivable)."""

    region: tuple[float, float, float, float]
    count: int
    radius_m: tuple[float, float] = (0.25, 0.6)
    height_m: tuple[float, float] = (0.2, 0.5)
    on_trails: bool = False


@dataclass(frozen=True, slots=True)
class TerrainParams:
    """All parameters of a terrain; `generate_terrain(params, seed)` builds it.

    Attributes:
        size_m: (width along x, height along y); the world spans [-W/2, W/2] x [-H/2, H/2].
        resolution_m: node spacing of the collision heightfield.
        ray_resolution_m: node spacing of the LiDAR's mesh (a multiple of resolution_m).
        hill_amplitude_m, hill_wavelength_m: large smooth hills (visible).
        bump_amplitude_m, bump_wavelength_m: metre-scale bumps (visible), std in metres.
        micro_wavelength_m: correlation length of the micro-roughness (collision only).
        meso_wavelength_m: correlation length of the visible meso-roughness.
        roughness_field_sigma, roughness_field_wavelength_m: the roughness field, a smooth
            log-normal factor (mean 1, log-std sigma, correlation `wavelength`) scaling every
            ground type's meso- and micro-roughness: within one ground type some places are
            rougher than others, to the eye and to the wheels alike. 0: uniform.
        base_ground: ground type everywhere before the patches.
        grounds, vegetations: the types the patches may name.
        patches: painted in order over the base.
        rocks, rock_fields: explicit rocks and random fields of rocks.
        keep_clear: polylines that rock fields stay away from (trails), with
            `keep_clear_radius_m`.
    """

    size_m: XY = (50.0, 40.0)
    resolution_m: float = 0.1
    ray_resolution_m: float = 0.2
    hill_amplitude_m: float = 0.0
    hill_wavelength_m: float = 12.0
    bump_amplitude_m: float = 0.0
    bump_wavelength_m: float = 1.5
    micro_wavelength_m: float = 0.25
    meso_wavelength_m: float = 0.3
    roughness_field_sigma: float = 0.0
    roughness_field_wavelength_m: float = 4.0
    base_ground: str = "firm"
    grounds: tuple[GroundType, ...] = (GroundType("firm"),)
    vegetations: tuple[VegetationType, ...] = ()
    patches: tuple[Patch, ...] = ()
    rocks: tuple[Rock, ...] = ()
    rock_fields: tuple[RockField, ...] = ()
    keep_clear: tuple[tuple[XY, ...], ...] = ()
    keep_clear_radius_m: float = 1.2

    def __post_init__(self) -> None:
        if min(self.size_m) < 4 * self.resolution_m or self.resolution_m <= 0:
            raise ConfigError(
                f"TerrainParams: bad size {self.size_m} / resolution {self.resolution_m}"
            )
        k = self.ray_resolution_m / self.resolution_m
        if abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise ConfigError(
                f"TerrainParams.ray_resolution_m ({self.ray_resolution_m}) must be a multiple of "
                f"resolution_m ({self.resolution_m})"
            )
        for s in self.size_m:
            n = s / self.ray_resolution_m
            if abs(n - round(n)) > 1e-6:
                raise ConfigError(
                    f"TerrainParams.size_m {self.size_m} must be a multiple of ray_resolution_m "
                    f"({self.ray_resolution_m})"
                )
        gnames = [g.name for g in self.grounds]
        vnames = [v.name for v in self.vegetations]
        if len(set(gnames)) != len(gnames) or len(set(vnames)) != len(vnames):
            raise ConfigError(f"duplicate ground or vegetation names: {gnames}, {vnames}")
        if self.base_ground not in gnames:
            raise ConfigError(f"base_ground {self.base_ground!r} is not one of {gnames}")
        for p in self.patches:
            if p.ground is not None and p.ground not in gnames:
                raise ConfigError(f"Patch ground {p.ground!r} is not one of {gnames}")
            if p.vegetation not in (None, "") and p.vegetation not in vnames:
                raise ConfigError(f"Patch vegetation {p.vegetation!r} is not one of {vnames}")

    def ground_index(self, name: str) -> int:
        """Index of the ground type called `name`."""
        return [g.name for g in self.grounds].index(name)


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """A generated terrain. Arrays are (rows, cols) over the node grid described in the module doc.

    Attributes:
        params, seed: what generated it.
        spec: grid whose cell centres are the nodes.
        height: collision surface (float32, m).
        smooth_height: the surface the LiDAR sees (float32, m).
        ground: index into params.grounds (int8).
        vegetation: index into params.vegetations, -1 where none (int8).
        canopy_m: canopy height above the ground, 0 where no vegetation (float32).
        rock_height_m: height of rocks above the ground beneath them, 0 elsewhere (float32).
        rocks: every rock (explicit and random).
        stones: (K, 4) float64 hidden stones: x, y, radius, height.
        tufts: (T, 4) float64 vegetation tufts for the LiDAR mesh: x, y, z, size.
    """

    params: TerrainParams
    seed: int
    spec: GridSpec
    height: F32
    smooth_height: F32
    ground: npt.NDArray[np.int8]
    vegetation: npt.NDArray[np.int8]
    canopy_m: F32
    rock_height_m: F32
    rocks: tuple[Rock, ...]
    stones: npt.NDArray[np.float64]
    tufts: npt.NDArray[np.float64]

    @property
    def rock_mask(self) -> npt.NDArray[np.bool_]:
        """Nodes under a rock taller than 3 cm."""
        return self.rock_height_m > 0.03

    @property
    def half_extent_m(self) -> XY:
        """(W/2, H/2)."""
        return self.params.size_m[0] / 2, self.params.size_m[1] / 2

    def _fractional_index(
        self, x: npt.ArrayLike, y: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        res = self.params.resolution_m
        hx, hy = self.half_extent_m
        fc = (np.asarray(x, np.float64) + hx) / res
        fr = (np.asarray(y, np.float64) + hy) / res
        rows, cols = self.height.shape
        return np.clip(fr, 0, rows - 1.000001), np.clip(fc, 0, cols - 1.000001)

    def _bilinear(self, grid: F32, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        fr, fc = self._fractional_index(x, y)
        r0 = np.floor(fr).astype(np.int64)
        c0 = np.floor(fc).astype(np.int64)
        tr, tc = fr - r0, fc - c0
        g = grid
        return (
            g[r0, c0] * (1 - tr) * (1 - tc)
            + g[r0, c0 + 1] * (1 - tr) * tc
            + g[r0 + 1, c0] * tr * (1 - tc)
            + g[r0 + 1, c0 + 1] * tr * tc
        )

    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Collision-surface height (m) at world (x, y), bilinear; clamped at the edges."""
        return self._bilinear(self.height, x, y)

    def smooth_height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Visible-surface height (m) at world (x, y), bilinear; clamped at the edges."""
        return self._bilinear(self.smooth_height, x, y)

    def nearest_index(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the nodes nearest to world (x, y), clamped at the edges."""
        fr, fc = self._fractional_index(x, y)
        return np.rint(fr).astype(np.int64), np.rint(fc).astype(np.int64)

    def inside(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """Whether (x, y) lies at least `margin_m` inside the terrain's edge."""
        hx, hy = self.half_extent_m
        return abs(x) <= hx - margin_m and abs(y) <= hy - margin_m


def _smooth_noise(
    rng: np.random.Generator, shape: tuple[int, int], sigma_cells: float
) -> np.ndarray:
    """Gaussian-filtered white noise with unit standard deviation."""
    white = rng.standard_normal(shape)
    f = ndimage.gaussian_filter(white, sigma=max(sigma_cells, 0.3), mode="wrap")
    std = float(f.std())
    return f / std if std > 0 else f


def _region_mask(
    xs: np.ndarray, ys: np.ndarray, region: tuple[float, float, float, float]
) -> np.ndarray:
    x0, y0, x1, y1 = region
    return ((ys >= y0) & (ys <= y1))[:, None] & ((xs >= x0) & (xs <= x1))[None, :]


def _distance_to_polyline(px: np.ndarray, py: np.ndarray, line: tuple[XY, ...]) -> np.ndarray:
    pts = np.asarray(line, np.float64)
    if len(pts) == 1:
        return np.hypot(px - pts[0, 0], py - pts[0, 1])
    best = np.full(np.shape(px), np.inf)
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / ll if ll > 0 else 0.0, 0.0, 1.0)
        best = np.minimum(best, np.hypot(px - (ax + t * dx), py - (ay + t * dy)))
    return best


def _rock_dome(
    xs: np.ndarray, ys: np.ndarray, rock: Rock, phase: float, shape_amp: float
) -> tuple[slice, slice, np.ndarray]:
    """The rock's height above the ground over its bounding window of the node grid."""
    res = xs[1] - xs[0]
    r_out = rock.radius_m * (1 + shape_amp) + res
    c0 = max(0, int(np.searchsorted(xs, rock.x - r_out)))
    c1 = min(len(xs), int(np.searchsorted(xs, rock.x + r_out)) + 1)
    r0 = max(0, int(np.searchsorted(ys, rock.y - r_out)))
    r1 = min(len(ys), int(np.searchsorted(ys, rock.y + r_out)) + 1)
    dx = xs[c0:c1][None, :] - rock.x
    dy = ys[r0:r1][:, None] - rock.y
    theta = np.arctan2(dy, dx)
    radius = rock.radius_m * (1 + shape_amp * np.cos(3 * theta + phase))
    q = 1 - (dx * dx + dy * dy) / (radius * radius)
    dome = rock.height_m * np.sqrt(np.clip(q, 0, None))
    return slice(r0, r1), slice(c0, c1), dome


def _scatter_domes(
    rng: np.random.Generator,
    cells: np.ndarray,
    per_m2: float,
    radius_m: tuple[float, float],
    mean_height_m: float,
    xs: np.ndarray,
    ys: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    res: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Small domes (stones) scattered over the node `cells` at `per_m2`: radius uniform in
    `radius_m`, height 0.6-1.4 x `mean_height_m`. Returns their height grid (shape of gx) and
    the (K, 4) x, y, radius, height of each."""
    heights = np.zeros(gx.shape)
    n = int(rng.poisson(per_m2 * cells.size * res * res)) if cells.size else 0
    if n == 0:
        return heights, np.zeros((0, 4))
    pick = rng.choice(cells, size=n, replace=True)
    x = gx.ravel()[pick] + rng.uniform(-res / 2, res / 2, n)
    y = gy.ravel()[pick] + rng.uniform(-res / 2, res / 2, n)
    rad = rng.uniform(*radius_m, n)
    hgt = mean_height_m * rng.uniform(0.6, 1.4, n)
    for j in range(n):
        rs, cs, dome = _rock_dome(xs, ys, Rock(x[j], y[j], rad[j], hgt[j]), 0.0, 0.0)
        heights[rs, cs] = np.maximum(heights[rs, cs], dome)
    return heights, np.stack([x, y, rad, hgt], axis=1)


def generate_terrain(params: TerrainParams, seed: int = 0) -> Terrain:
    """Build the terrain that `params` and `seed` describe (deterministic)."""
    if not isinstance(seed, int | np.integer):
        raise InputError(f"seed must be an int, got {seed!r}")
    seed = int(seed)
    res = params.resolution_m
    w, h = params.size_m
    ncol = round(w / res) + 1
    nrow = round(h / res) + 1
    xs = -w / 2 + np.arange(ncol) * res
    ys = -h / 2 + np.arange(nrow) * res
    shape = (nrow, ncol)
    gx, gy = np.meshgrid(xs, ys)

    def stream(*key: int) -> np.random.Generator:
        return np.random.default_rng([seed, *key])

    # Visible surface: hills + bumps.
    smooth = np.zeros(shape)
    if params.hill_amplitude_m > 0:
        hills = _smooth_noise(stream(_S_HILLS), shape, params.hill_wavelength_m / res / 4)
        smooth += params.hill_amplitude_m * hills / max(float(np.abs(hills).max()), 1e-9)
    if params.bump_amplitude_m > 0:
        smooth += params.bump_amplitude_m * _smooth_noise(
            stream(_S_BUMPS), shape, params.bump_wavelength_m / res / 4
        )

    # Ground types and vegetation, painted in order.
    ground = np.full(shape, params.ground_index(params.base_ground), np.int8)
    veg = np.full(shape, -1, np.int8)
    vnames = [v.name for v in params.vegetations]
    for i, patch in enumerate(params.patches):
        mask = _region_mask(xs, ys, patch.region)
        if patch.coverage < 1.0:
            blobs = _smooth_noise(stream(_S_PATCH, i), shape, patch.blob_radius_m / res / 2)
            inside = blobs[mask]
            thr = np.quantile(inside, 1 - patch.coverage) if inside.size else 0.0
            mask = mask & (blobs >= thr)
        if patch.ground is not None:
            ground[mask] = params.ground_index(patch.ground)
        if patch.vegetation == "":
            veg[mask] = -1
        elif patch.vegetation is not None:
            veg[mask] = vnames.index(patch.vegetation)

    # Rocks: explicit ones, then random fields that keep clear of the trails.
    rocks: list[Rock] = list(params.rocks)
    for i, rf in enumerate(params.rock_fields):
        rng = stream(_S_ROCKS, i)
        x0, y0, x1, y1 = rf.region
        placed = 0
        for _ in range(rf.count * 50):
            if placed >= rf.count:
                break
            x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
            rad = float(rng.uniform(*rf.radius_m))
            hgt = float(rng.uniform(*rf.height_m))
            clear = params.keep_clear_radius_m + 1.2 * rad
            if not rf.on_trails and any(
                float(_distance_to_polyline(np.array(x), np.array(y), line)) < clear
                for line in params.keep_clear
            ):
                continue
            if abs(x) > w / 2 - 1.0 - rad or abs(y) > h / 2 - 1.0 - rad:
                continue
            rocks.append(Rock(x, y, rad, hgt))
            placed += 1
    rock_h = np.zeros(shape)
    shape_rng = stream(_S_ROCKS, 1000)
    for rock in rocks:
        rs, cs, dome = _rock_dome(xs, ys, rock, float(shape_rng.uniform(0, 2 * np.pi)), 0.2)
        rock_h[rs, cs] = np.maximum(rock_h[rs, cs], dome)
    smooth += rock_h
    veg[rock_h > 0.03] = -1

    # Cobbles: small visible stones on the ground types that have them (both surfaces).
    cobble_h = np.zeros(shape)
    for gi, gt in enumerate(params.grounds):
        if gt.cobbles_per_m2 > 0:
            cells = np.flatnonzero(ground.ravel() == gi)
            dome_h, _ = _scatter_domes(
                stream(_S_COBBLES, gi), cells, gt.cobbles_per_m2, gt.cobble_radius_m,
                gt.cobble_height_m, xs, ys, gx, gy, res,
            )  # fmt: skip
            cobble_h = np.maximum(cobble_h, dome_h)
    smooth += cobble_h

    # The roughness field: a smooth log-normal factor on every ground type's roughness.
    if params.roughness_field_sigma > 0:
        z = _smooth_noise(stream(_S_ROUGH), shape, params.roughness_field_wavelength_m / res / 4)
        sig = params.roughness_field_sigma
        # clipped to [0.5, 1.6]: the roughest places stay drivable (unclipped, +2 sigma
        # doubled env1's wet-road micro-roughness to 6 cm and the robot stuck in its pits)
        rough = np.clip(np.exp(sig * z - sig * sig / 2), 0.5, 1.6)
    else:
        rough = np.ones(shape)
    # Visible meso-roughness (in both surfaces), by ground type.
    mesos = np.array([g.meso_roughness_m for g in params.grounds])
    if mesos.any():
        meso_map = ndimage.gaussian_filter(mesos[ground], sigma=2.0, mode="nearest")
        meso = _smooth_noise(stream(_S_MESO), shape, params.meso_wavelength_m / res / 4)
        smooth += rough * meso_map * meso

    # Canopy height: type height with +-25 % smooth variation.
    canopy = np.zeros(shape)
    if params.vegetations:
        var = np.clip(_smooth_noise(stream(_S_CANOPY), shape, 0.6 / res), -2, 2)
        heights = np.array([v.height_m for v in params.vegetations])
        has = veg >= 0
        canopy[has] = heights[veg[has]] * (1 + 0.125 * var[has])

    # Collision surface: visible + micro-roughness (amplitude by ground type) + hidden stones.
    amps = np.array([g.micro_roughness_m for g in params.grounds])
    amp_map = ndimage.gaussian_filter(amps[ground], sigma=2.0, mode="nearest")
    micro = _smooth_noise(stream(_S_MICRO), shape, params.micro_wavelength_m / res / 4)
    fills = np.array([g.cobble_fill for g in params.grounds])
    # the field's micro-roughness is capped at MAX_MICRO_M: deeper, the robot sticks in the pits
    micro_amp = np.minimum(rough * amp_map, MAX_MICRO_M)
    collision = smooth + micro_amp * micro - fills[ground] * cobble_h
    stones: list[tuple[float, float, float, float]] = []
    for k, vt in enumerate(params.vegetations):
        if vt.hidden_stones_per_m2 <= 0:
            continue
        cells = np.flatnonzero(veg.ravel() == k)
        stone_h, hidden = _scatter_domes(
            stream(_S_STONES, k), cells, vt.hidden_stones_per_m2, (0.08, 0.15),
            vt.stone_height_m, xs, ys, gx, gy, res,
        )  # fmt: skip
        collision += stone_h
        stones.extend((float(a), float(b), float(c), float(d)) for a, b, c, d in hidden)

    # LiDAR tufts inside the canopy: more near the top, as foliage is.
    tufts: list[np.ndarray] = []
    for k, vt in enumerate(params.vegetations):
        rng = stream(_S_VEG, k)
        cells = np.flatnonzero(veg.ravel() == k)
        if cells.size == 0 or vt.density <= 0:
            continue
        per_m2, half_size = tuft_shape(vt.height_m)
        n = int(rng.poisson(per_m2 * vt.density * cells.size * res * res))
        pick = rng.choice(cells, size=n, replace=True)
        tx = gx.ravel()[pick] + rng.uniform(-res / 2, res / 2, n)
        ty = gy.ravel()[pick] + rng.uniform(-res / 2, res / 2, n)
        top = canopy.ravel()[pick]
        tz = smooth.ravel()[pick] + top * np.sqrt(rng.uniform(0.05, 1.0, n))
        size = rng.uniform(*half_size, n)
        tufts.append(np.stack([tx, ty, tz, size], axis=1))

    spec = GridSpec(res, shape, (-w / 2 - res / 2, -h / 2 - res / 2))
    return Terrain(
        params=params,
        seed=seed,
        spec=spec,
        height=collision.astype(np.float32),
        smooth_height=smooth.astype(np.float32),
        ground=ground,
        vegetation=veg,
        canopy_m=canopy.astype(np.float32),
        rock_height_m=rock_h.astype(np.float32),
        rocks=tuple(rocks),
        stones=np.asarray(stones, np.float64).reshape(-1, 4),
        tufts=np.concatenate(tufts) if tufts else np.zeros((0, 4)),
    )


def traversable_mask(
    terrain: Terrain,
    max_step_m: float = 0.1,
    max_slope_deg: float = 25.0,
    robot_radius_m: float = 0.45,
) -> npt.NDArray[np.bool_]:
    """Nodes the robot's centre can occupy: away from rocks taller than `max_step_m` and from
    visible slopes steeper than `max_slope_deg` at the wheels' scale (the surface smoothed over
    0.2 m), grown by `robot_radius_m`."""
    res = terrain.params.resolution_m
    # slopes at the wheels' scale: centimetre roughness and cobbles are driven over
    surface = ndimage.gaussian_filter(terrain.smooth_height.astype(np.float64), 0.2 / res)
    gy, gx = np.gradient(surface, res)
    steep = np.hypot(gx, gy) > math.tan(math.radians(max_slope_deg))
    blocked = (terrain.rock_height_m > max_step_m) | steep
    r = max(1, round(robot_radius_m / res))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = xx * xx + yy * yy <= r * r
    return ~ndimage.binary_dilation(blocked, structure=disk)


def reachable(terrain: Terrain, start_xy: XY, goal_xy: XY, **kwargs: float) -> bool:
    """Whether a collision-free (by `traversable_mask`) 8-connected path joins start and goal."""
    free = traversable_mask(terrain, **kwargs)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), bool))
    sr, sc = terrain.nearest_index(start_xy[0], start_xy[1])
    gr, gc = terrain.nearest_index(goal_xy[0], goal_xy[1])
    a, b = int(labels[int(sr), int(sc)]), int(labels[int(gr), int(gc)])
    return a > 0 and a == b


def route_clear(
    terrain: Terrain, route: tuple[XY, ...], step_m: float = 0.1, **kwargs: float
) -> bool:
    """Whether every point along the polyline `route` is traversable."""
    free = traversable_mask(terrain, **kwargs)
    pts = densify(route, step_m)
    r, c = terrain.nearest_index(pts[:, 0], pts[:, 1])
    return bool(free[r, c].all())


def densify(route: tuple[XY, ...] | np.ndarray, step_m: float) -> np.ndarray:
    """(N, 2) points every `step_m` along a polyline (its vertices included)."""
    pts = np.asarray(route, np.float64).reshape(-1, 2)
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / step_m))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)
