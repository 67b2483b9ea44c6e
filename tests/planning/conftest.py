from __future__ import annotations

import numpy as np
import pytest

from arte.core.costmap import Costmap
from arte.core.types import GridSpec


def make_costmap(
    cost: np.ndarray,
    lethal: np.ndarray | None = None,
    unknown: np.ndarray | None = None,
    resolution_m: float = 0.1,
) -> Costmap:
    h, w = cost.shape
    spec = GridSpec(resolution_m, (h, w), (0.0, 0.0))
    z = np.zeros((h, w), np.bool_)
    return Costmap(
        spec,
        cost.astype(np.float32),
        np.zeros((h, w), np.float32),
        z.copy() if lethal is None else lethal,
        z.copy() if unknown is None else unknown,
    )


def random_costmap(seed: int, cells: int = 100, resolution_m: float = 0.1) -> Costmap:
    """Smooth random costs with lethal discs; the corners (1 m) stay free."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    noise = gaussian_filter(rng.standard_normal((cells, cells)), cells / 20)
    cost = (noise - noise.min()) / (noise.max() - noise.min())
    cm = make_costmap(cost, resolution_m=resolution_m)
    gx, gy = cm.spec.cell_centers()
    size = cells * resolution_m
    lethal = np.zeros((cells, cells), np.bool_)
    for _ in range(6):
        cx, cy = rng.uniform(0.25 * size, 0.75 * size, 2)
        lethal |= (gx - cx) ** 2 + (gy - cy) ** 2 <= (rng.uniform(0.05, 0.12) * size) ** 2
    return make_costmap(cost, lethal, resolution_m=resolution_m)


@pytest.fixture
def uniform_costmap() -> Costmap:
    return make_costmap(np.zeros((100, 100)))
