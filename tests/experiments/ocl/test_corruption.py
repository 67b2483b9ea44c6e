from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from arte.core.errors import ConfigError, InputError
from arte.experiments.ocl.corruption import (
    BLUR_SIGMAS,
    CORRUPTIONS,
    NOISE_FACTORS,
    OCCLUSION_FRACTIONS,
    corrupt,
    severity,
)


def _images(n: int = 64, size: int = 28) -> np.ndarray:
    """Smooth random images with edges (blur has something to remove), in [0, 1]."""
    rng = np.random.default_rng(0)
    x = gaussian_filter(rng.random((n, 1, size, size)), sigma=(0, 0, 1.0, 1.0))
    x = (x > 0.5).astype(np.float32) * 0.8 + 0.1
    return x.astype(np.float32)


def test_levels_are_the_papers():
    assert NOISE_FACTORS[0] == 0 and NOISE_FACTORS[-1] == pytest.approx(3.6)
    assert NOISE_FACTORS[1] == pytest.approx(0.4)
    assert BLUR_SIGMAS[1] == pytest.approx(0.28, abs=0.005) and BLUR_SIGMAS[-1] == 2.5
    assert OCCLUSION_FRACTIONS[1] == pytest.approx(0.07, abs=0.005)
    assert OCCLUSION_FRACTIONS[-1] == pytest.approx(0.6)


@pytest.mark.parametrize("name", CORRUPTIONS)
def test_severity_rises_monotonically(name):
    x = _images()
    dist = []
    for level in range(10):
        y = corrupt(x, name, level, np.random.default_rng(level))
        assert y.dtype == np.float32 and y.shape == x.shape
        assert y.min() >= 0.0 and y.max() <= 1.0
        dist.append(float(np.abs(y - x).mean()))
    assert dist[0] == 0.0  # level 0 is clean
    assert all(b > a for a, b in pairwise(dist)), dist
    params = [severity(name, k) for k in range(10)]
    assert all(b > a for a, b in pairwise(params))


def test_occlusion_is_a_white_square_of_the_right_side():
    x = np.zeros((5, 3, 20, 20), dtype=np.float32)
    y = corrupt(x, "occlusion", 9, np.random.default_rng(0))  # side 0.6 · 20 = 12
    for img in y:
        assert (img == 1.0).all(axis=0).sum() == 144


def test_blur_is_per_image():
    x = _images(4)
    y = corrupt(x, "blur", 5, np.random.default_rng(0))
    one = corrupt(x[2:3], "blur", 5, np.random.default_rng(0))
    np.testing.assert_allclose(y[2:3], one, atol=1e-6)


def test_bad_arguments():
    with pytest.raises(ConfigError):
        severity("fog", 1)
    with pytest.raises(ConfigError):
        severity("noise", 10)
    with pytest.raises(InputError):
        corrupt(np.zeros((2, 28, 28)), "noise", 1, np.random.default_rng(0))
