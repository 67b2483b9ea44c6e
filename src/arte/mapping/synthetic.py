"""Synthetic terrains and a ray-marched LiDAR for tests, demos and benchmarks (no physics).

The physics simulator lives in `arte.sim`; this module only needs numpy, so the mapping layer can
be exercised on analytic surfaces whose slope and roughness are known exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from arte.core.errors import InputError
from arte.core.types import F32, F64, Pose

HeightFn = Callable[[F64, F64], F64]
"""z = f(x, y) on arrays of world coordinates, metres."""


def plane(slope_rad: float = 0.0, azimuth_rad: float = 0.0, z0: float = 0.0) -> HeightFn:
    """A plane through (0, 0, z0) rising at `slope_rad` towards `azimuth_rad`."""
    t = math.tan(slope_rad)
    ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
    return lambda x, y: z0 + t * (x * ca + y * sa)


def step(height_m: float, x_step: float = 0.0) -> HeightFn:
    """Flat ground with a step of `height_m` for x >= x_step."""
    return lambda x, y: np.where(x >= x_step, height_m, 0.0)


@dataclass(frozen=True, slots=True)
class DemoTerrain:
    """A seeded rolling terrain with a ridge, a ditch, boulders and a rough patch.

    Attributes:
        seed: random seed of the bumps and boulders.
        size_m: side of the square area the features are spread over, metres.
    """

    seed: int = 0
    size_m: float = 20.0

    def __call__(self, x: F64, y: F64) -> F64:
        rng = np.random.default_rng(self.seed)
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = 0.25 * np.sin(0.35 * x + 0.4) * np.cos(0.3 * y - 0.2)
        z = z + 0.6 * np.exp(-(((x - 4.0) / 1.2) ** 2))  # a ridge along y at x = 4 m
        z = z - 0.4 * np.exp(-(((y + 4.0) / 0.8) ** 2))  # a ditch along x at y = -4 m
        half = self.size_m / 2
        for _ in range(12):  # boulders
            cx, cy = rng.uniform(-half + 1, half - 1, 2)
            r = rng.uniform(0.2, 0.5)
            hgt = rng.uniform(0.2, 0.6)
            d2 = ((x - cx) ** 2 + (y - cy) ** 2) / (r * r)
            z = z + hgt * np.sqrt(np.clip(1.0 - d2, 0.0, None))
        # A rough patch (fine-scale bumps) in the north-west quadrant.
        rough = (x < -2.0) & (y > 2.0)
        z = z + np.where(rough, 0.04 * np.sin(31.0 * x) * np.sin(27.0 * y), 0.0)
        return z


@dataclass(frozen=True, slots=True)
class LidarModel:
    """A spinning multi-beam LiDAR (Velodyne VLP-16 like).

    Attributes:
        beams: vertical channels.
        columns: azimuth steps per revolution.
        fov_deg: (lowest, highest) beam elevation, degrees.
        max_range_m: farthest return, metres.
        range_noise_m: standard deviation of the range noise, metres.
        step_m: ray-marching step, metres (smaller is slower and more exact).
    """

    beams: int = 16
    columns: int = 1024
    fov_deg: tuple[float, float] = (-15.0, 15.0)
    max_range_m: float = 30.0
    range_noise_m: float = 0.01
    step_m: float = 0.05

    def directions(self) -> F64:
        """(beams * columns, 3) unit ray directions in the sensor frame."""
        el = np.radians(np.linspace(self.fov_deg[0], self.fov_deg[1], self.beams))
        az = np.linspace(-math.pi, math.pi, self.columns, endpoint=False)
        e, a = np.meshgrid(el, az, indexing="ij")
        d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
        return d.reshape(-1, 3)


def scan_heightfield(
    height: HeightFn,
    sensor: Pose,
    lidar: LidarModel | None = None,
    rng: np.random.Generator | None = None,
) -> F32:
    """Ray-march a LiDAR at `sensor` against z = height(x, y); returns (N, 3) world hits (float32).

    Rays that reach `max_range_m` without hitting are dropped; hits are refined by bisection
    between the last two march steps, then range noise is added along the ray.
    """
    lidar = lidar or LidarModel()
    if lidar.step_m <= 0 or lidar.max_range_m <= 0:
        raise InputError(f"LidarModel needs step_m and max_range_m > 0, got {lidar!r}")
    rng = rng or np.random.default_rng(0)
    dirs = lidar.directions() @ sensor.rotation_matrix().T
    origin = np.asarray(sensor.position, dtype=np.float64)
    n_steps = int(math.ceil(lidar.max_range_m / lidar.step_m))
    t_hit = np.full(dirs.shape[0], np.nan)
    alive = np.arange(dirs.shape[0])
    for s in range(1, n_steps + 1):
        t = s * lidar.step_m
        p = origin + dirs[alive] * t
        below = p[:, 2] <= height(p[:, 0], p[:, 1])
        if below.any():
            idx = alive[below]
            lo = np.full(idx.shape[0], t - lidar.step_m)
            hi = np.full(idx.shape[0], t)
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                q = origin + dirs[idx] * mid[:, None]
                under = q[:, 2] <= height(q[:, 0], q[:, 1])
                hi = np.where(under, mid, hi)
                lo = np.where(under, lo, mid)
            t_hit[idx] = 0.5 * (lo + hi)
            alive = alive[~below]
        if alive.size == 0:
            break
    ok = np.isfinite(t_hit)
    r = t_hit[ok] + rng.normal(0.0, lidar.range_noise_m, int(ok.sum()))
    pts = origin + dirs[ok] * r[:, None]
    return pts.astype(np.float32)


def sample_surface(
    height: HeightFn,
    n: int,
    bounds: tuple[float, float, float, float],
    rng: np.random.Generator,
    noise_m: float = 0.0,
) -> F32:
    """(n, 3) float32 points uniform in x, y within (xmin, xmax, ymin, ymax) on the surface."""
    xmin, xmax, ymin, ymax = bounds
    x = rng.uniform(xmin, xmax, n)
    y = rng.uniform(ymin, ymax, n)
    z = height(x, y) + (rng.normal(0.0, noise_m, n) if noise_m > 0 else 0.0)
    return np.column_stack([x, y, z]).astype(np.float32)
