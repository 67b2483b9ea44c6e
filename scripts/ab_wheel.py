"""A/B in one process: the costmap's dense pass and one ERU step with Π_θ's pooled wheel
embedding against the first design ("conv"), on a 400 x 400 map (the default), alternated.

    python scripts/ab_wheel.py [reps]
"""

import sys
import time

import numpy as np
import torch

from arte.core.types import GridSpec
from arte.costmap.build import model_costmap
from arte.learning import make_learner
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import make_model

reps = int(sys.argv[1]) if len(sys.argv) > 1 else 30
torch.set_num_threads(1)
rng = np.random.default_rng(0)
n = 400
cn = rng.uniform(0, 0.4, (3, n, n)).astype(np.float32)
known = rng.uniform(size=(n, n)) > 0.3
lethal = rng.uniform(size=(n, n)) > 0.999
spec = GridSpec(0.05, (n, n), (-10.0, -10.0))
times: dict[str, dict[str, list[float]]] = {}
setups = {}
for wheel in ("pooled", "conv"):
    cfg = ArteConfig(model_wheel=wheel)
    model = make_model(cfg)
    learner = make_learner("eru", model, (3, 10, 10), cfg.num_classes, cfg.ocl, 0)
    x = torch.rand(500, 3, 10, 10) * 0.4
    y = torch.randint(0, 10, (500,))
    for i in range(0, 500, 10):
        learner.observe(x[i : i + 10], y[i : i + 10])  # a full memory, as in the loop
    setups[wheel] = (cfg, model, learner, x, y)
    times[wheel] = {"costmap": [], "eru_step": []}
for _r in range(reps):
    for wheel, (cfg, model, learner, x, y) in setups.items():
        t0 = time.perf_counter()
        with torch.no_grad():
            model_costmap(model, cn, known, lethal, spec, cfg.costmap)
        t1 = time.perf_counter()
        learner.observe(x[:10], y[:10])
        t2 = time.perf_counter()
        times[wheel]["costmap"].append((t1 - t0) * 1e3)
        times[wheel]["eru_step"].append((t2 - t1) * 1e3)
for wheel, t in times.items():
    print(
        wheel,
        " ".join(
            f"{k} p50 {np.median(v):.2f} ms p95 {np.percentile(v, 95):.2f} ms" for k, v in t.items()
        ),
    )
p, c = times["pooled"], times["conv"]
print(
    "pooled / conv, p50: costmap {:.2f}, ERU step {:.2f}".format(
        np.median(p["costmap"]) / np.median(c["costmap"]),
        np.median(p["eru_step"]) / np.median(c["eru_step"]),
    )
)
