"""A/B: GridMap.layers() + nature_cost after one synthetic scan, cn=planefit vs cn=cell, same process."""

import time

import numpy as np

from arte.mapping import GridMap, GridMapConfig

rng = np.random.default_rng(0)


def scan(i):
    n = 16 * 1024
    r = rng.uniform(1, 10, n)
    a = rng.uniform(-np.pi, np.pi, n)
    x, y = r * np.cos(a) + 0.05 * i, r * np.sin(a)
    z = 0.05 * np.sin(x) + rng.normal(0, 0.005, n)
    return np.stack([x, y, z], 1).astype(np.float32)


res = {}
for rule in ("cell", "planefit", "cell", "planefit"):
    g = GridMap(GridMapConfig(cn=rule))
    for i in range(5):
        g.insert(scan(i))
        g.layers()
        g.nature_cost()
    ts = []
    for i in range(5, 45):
        g.move_to((0.05 * i, 0.0, 0.0))
        g.insert(scan(i))
        t = time.perf_counter()
        lay = g.layers()
        g.nature_cost(lay)
        ts.append(time.perf_counter() - t)
    res.setdefault(rule, []).append(np.median(ts) * 1e3)
print({k: [round(v, 2) for v in vs] for k, vs in res.items()})
