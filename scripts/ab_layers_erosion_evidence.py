"""A/B in one process: the map_layers stage (layers + C_n + constraint mask) with BASE's
erosion kernel and the evidence rule composed over the whole map (as at ecbefd4), against this
tree's erosion and one-pass evidence rule (issue 32), on the scans of `arte bench cycle`
(demo terrain, 16 x 1024, 1 m/s), driven four times over; the two alternate cycle by cycle on
the same map, the masks checked equal every cycle.

    PYTHONPATH=src python scripts/ab_layers_erosion_evidence.py [BASE]
"""

import importlib.util
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

import arte.mapping.gridmap as gm
from arte.bench.cycle import _scans
from arte.core.types import PointCloud
from arte.mapping import _kernels as k
from arte.mapping.config import GridMapConfig
from arte.mapping.gridmap import GridMap, height_rule
from arte.mapping.synthetic import DemoTerrain, LidarModel

base = sys.argv[1] if len(sys.argv) > 1 else "ecbefd4"
src = subprocess.run(
    ["git", "show", f"{base}:src/arte/mapping/_kernels.py"], capture_output=True, text=True,
    check=True,
).stdout.replace("cache=True", "cache=False")  # fmt: skip
with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
    f.write(src)
spec = importlib.util.spec_from_file_location("base_kernels", f.name)
assert spec is not None and spec.loader is not None
old_k = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old_k)
numba.set_num_threads(1)


def composed_rule(layers, config):  # the evidence rule before the one-pass kernel
    tall = height_rule(layers, config)
    permeable = np.empty(layers.spec.shape, np.bool_)
    k.permeable(
        np.ascontiguousarray(layers.pass_through), np.ascontiguousarray(layers.count),
        config.permeable_radius_cells, config.permeable_fraction, permeable,
    )  # fmt: skip
    near = layers.near_returns
    confirmed = (near >= config.confirm_min_returns) | (layers.scans >= config.confirm_min_scans)
    cleared = layers.traversed & (near < config.traversed_min_returns)
    return tall & ~permeable & confirmed & ~cleared


new_hag, new_rule = k.height_above_ground, gm.constraint_mask
scans = _scans(DemoTerrain(0, size_m=40.0), 40, LidarModel())
x0, _, z0 = scans[0][0].position
m = GridMap(GridMapConfig(size_m=20.0), center_xy=(x0, 0.0), robot_z=z0 - 0.6)
times: dict[str, list[float]] = {"before": [], "after": []}
for i, (pose, local) in enumerate(scans * 4):
    name = "before" if i % 2 == 0 else "after"
    k.height_above_ground = old_k.height_above_ground if name == "before" else new_hag
    rule = composed_rule if name == "before" else new_rule
    p = pose.position
    m.move_to((p[0], p[1], p[2] - 0.6))
    m.insert(PointCloud(local + np.asarray(p, np.float32), "odom", 0.0), origin=p)
    t = time.perf_counter()
    lay = m.layers()
    m.nature_cost(lay)
    mask = rule(lay, m.config)
    dt = (time.perf_counter() - t) * 1e3
    assert np.array_equal(mask, new_rule(lay, m.config))
    if i >= 10:
        times[name].append(dt)
b, a = np.array(times["before"]), np.array(times["after"])
print(
    f"layers + C_n + constraint, ms: before p50 {np.median(b):.2f} p95 {np.percentile(b, 95):.2f}, "
    f"after p50 {np.median(a):.2f} p95 {np.percentile(a, 95):.2f}, "
    f"before / after {np.median(b) / np.median(a):.2f}"
)
