"""A/B in one process: the map_layers stage (layers + C_n + constraint mask) with the plane fit
redone over the whole map each cycle (the kernel of BASE, loaded from git) against the
incremental fit, on the scans of `arte bench cycle` (demo terrain, 16 x 1024, 1 m/s).

    PYTHONPATH=src python scripts/ab_layers_incremental.py [BASE] [CYCLES]

Both maps get the same scans; the two are timed alternately within every cycle.
"""

import importlib.util
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from arte.bench.cycle import SCAN_HZ, SPEED_MPS, _scans
from arte.mapping import GridMap, GridMapConfig
from arte.mapping.synthetic import DemoTerrain, LidarModel

base = sys.argv[1] if len(sys.argv) > 1 else "3a60b2f"
cycles = int(sys.argv[2]) if len(sys.argv) > 2 else 100
src = subprocess.run(
    ["git", "show", f"{base}:src/arte/mapping/_kernels.py"],
    capture_output=True,
    text=True,
    check=True,
).stdout
with tempfile.NamedTemporaryFile("w", suffix="_old_kernels.py", delete=False) as f:
    f.write(src)
spec = importlib.util.spec_from_file_location("old_kernels", f.name)
old = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old)


class WholeMap(GridMap):
    """The layers of BASE: the plane fit over the whole logical elevation every call."""

    def _surface_layers(self, elevation, whole):  # type: ignore[no-untyped-def]
        cfg = self.config
        e = np.ascontiguousarray(elevation, dtype=np.float32)
        s, q = np.empty_like(e), np.empty_like(e)
        r = cfg.plane_fit_radius(cfg.slope_window_m)
        old.plane_fit(
            e, self._z_ref, r, cfg.plane_fit_min_cells(cfg.slope_window_m), cfg.resolution_m,
            s, q, max(1, min(numba.get_num_threads(), e.shape[0])),
        )  # fmt: skip
        return s, q


numba.set_num_threads(1)  # as the cycle bench (map_threads=1)
terrain = DemoTerrain(0, size_m=40.0)
scans = _scans(terrain, 20, LidarModel())
cfg = GridMapConfig()
maps = {"whole": WholeMap(cfg, robot_z=0.6), "incremental": GridMap(cfg, robot_z=0.6)}
times: dict[str, list[float]] = {name: [] for name in maps}
worst = 0.0
for c in range(cycles + 5):
    pose, local = scans[c % len(scans)]
    shift = (c // len(scans)) * len(scans) * SPEED_MPS / SCAN_HZ
    x, y, z = pose.position
    pts = (local + np.array([x + shift, y, z], np.float32)).astype(np.float32)
    out = {}
    for name in maps if c % 2 == 0 else reversed(list(maps)):
        g = maps[name]
        g.move_to((x + shift, y, z - 0.6))
        g.insert(pts, origin=(x + shift, y, z))
        t0 = time.perf_counter()
        lay = g.layers()
        g.nature_cost(lay)
        g.constraint_mask(lay)
        if c >= 5:
            times[name].append((time.perf_counter() - t0) * 1e3)
        out[name] = lay
    a, b = out["whole"], out["incremental"]
    assert np.array_equal(np.isnan(a.surface_slope), np.isnan(b.surface_slope))
    np.testing.assert_allclose(
        b.surface_slope, a.surface_slope, rtol=0, atol=2e-5
    )  # atan polynomial
    np.testing.assert_allclose(b.surface_roughness, a.surface_roughness, rtol=1e-4, atol=1e-6)
    diff = np.abs(b.surface_slope - a.surface_slope)
    worst = max(worst, float(np.max(diff[np.isfinite(diff)], initial=0.0)))
for name, ts in times.items():
    print(f"{name}: p50 {np.median(ts):.2f} ms, p95 {np.percentile(ts, 95):.2f} ms ({len(ts)})")
print(
    f"ratio p50 {np.median(times['whole']) / np.median(times['incremental']):.2f}; "
    f"largest slope difference {worst:.2e} rad"
)
