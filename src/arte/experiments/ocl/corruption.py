"""Corruptions of the domain-incremental streams (Mai et al. 2022's NS-MiniImageNet recipe).

Ten severity levels per corruption, level 0 = clean; every output is clipped to [0, 1].
Images are float32 `(N, C, H, W)` in [0, 1].

* noise: x + f·N(0, 0.1) with f = 0, 0.4, ..., 3.6 (additive Gaussian, std 0.1·f);
* blur: Gaussian blur of each image (each channel) with σ = 0, 0.28, ..., 2.5 pixels
  (`numpy.linspace(0, 2.5, 10)`);
* occlusion: a white (value 1) square whose side is 0, 0.07, ..., 0.6 of the image side
  (`numpy.linspace(0, 0.6, 10)`), at a uniformly random position per image.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from arte.core.errors import ConfigError, InputError

N_LEVELS = 10
NOISE_FACTORS = tuple(float(f) for f in np.round(np.arange(N_LEVELS) * 0.4, 6))
BLUR_SIGMAS = tuple(float(s) for s in np.linspace(0.0, 2.5, N_LEVELS))
OCCLUSION_FRACTIONS = tuple(float(s) for s in np.linspace(0.0, 0.6, N_LEVELS))
CORRUPTIONS = ("noise", "blur", "occlusion")


def severity(corruption: str, level: int) -> float:
    """The parameter of `corruption` at `level` (noise factor f, blur σ px, occlusion side)."""
    table = {"noise": NOISE_FACTORS, "blur": BLUR_SIGMAS, "occlusion": OCCLUSION_FRACTIONS}
    if corruption not in table:
        raise ConfigError(f"unknown corruption {corruption!r}; choose one of {CORRUPTIONS}")
    if not 0 <= level < N_LEVELS:
        raise ConfigError(f"level must lie in [0, {N_LEVELS}), got {level}")
    return table[corruption][level]


def _check(x: np.ndarray) -> None:
    if not isinstance(x, np.ndarray) or x.ndim != 4 or x.dtype != np.float32:
        raise InputError(
            f"images must be a float32 (N, C, H, W) array, got "
            f"{getattr(x, 'dtype', type(x).__name__)} {getattr(x, 'shape', '')}"
        )


def add_noise(x: np.ndarray, factor: float, rng: np.random.Generator) -> np.ndarray:
    """x + factor·N(0, 0.1), clipped to [0, 1]."""
    _check(x)
    if factor == 0:
        return np.clip(x, 0.0, 1.0)
    noise = rng.normal(0.0, 0.1, size=x.shape).astype(np.float32)
    return np.clip(x + np.float32(factor) * noise, 0.0, 1.0)


def blur(x: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur of every image and channel over (H, W) with σ in pixels, clipped."""
    _check(x)
    if sigma_px == 0:
        return np.clip(x, 0.0, 1.0)
    out = gaussian_filter(x, sigma=(0.0, 0.0, sigma_px, sigma_px), mode="reflect")
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def occlude(x: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """A white square of side round(fraction·min(H, W)) pixels at a random place per image."""
    _check(x)
    out = np.clip(x, 0.0, 1.0).copy()
    n, _, h, w = x.shape
    side = round(fraction * min(h, w))
    if side == 0:
        return out
    rows = rng.integers(0, h - side + 1, size=n)
    cols = rng.integers(0, w - side + 1, size=n)
    for i in range(n):
        out[i, :, rows[i] : rows[i] + side, cols[i] : cols[i] + side] = 1.0
    return out


def corrupt(x: np.ndarray, corruption: str, level: int, rng: np.random.Generator) -> np.ndarray:
    """Apply `corruption` at severity `level` (0..9) to images `x` `(N, C, H, W)`."""
    value = severity(corruption, level)
    if corruption == "noise":
        return add_noise(x, value, rng)
    if corruption == "blur":
        return blur(x, value)
    return occlude(x, value, rng)
