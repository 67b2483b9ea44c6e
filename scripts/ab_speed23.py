"""A/B of issue 23's speed step: `arte bench mapping` and `arte bench cycle` on the code before
(BASE) and on this tree, alternated in separate processes on the same machine, and a check
that the two compute the same bits (map moments of a 1 M-point insert, costmaps of the cycle
bench's drive at the default stride, at stride 1 and over three headings).

    PYTHONPATH=src python scripts/ab_speed23.py [BASE] [ROUNDS] [CYCLES] [OUT.json]

BASE is a commit (exported with `git archive`) or a directory holding the old tree's `src`
(default d845d2c, the commit before issue 23). The machine is shared: compare the ratios of
one run (each against the plain references it measured, or after ÷ before of the same round),
not absolute figures across runs; the load average is printed beside every process.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import hashlib, json, sys
import numpy as np, torch
task, cycles = sys.argv[1], int(sys.argv[2])
torch.set_num_threads(1)
if task == "mapping":
    from arte.bench.mapping import run
    r = run(points=1_000_000, runs=7)
    out = {k: getattr(r, k) for k in ("points_per_s", "reference_points_per_s", "ratio",
                                      "scan_insert_ms", "scan_layers_ms")}
elif task == "cycle":
    from arte.bench.cycle import run
    out = run(cycles=cycles, sweep=False)
else:  # the bits both trees must share
    from arte.bench.cycle import _scans
    from arte.costmap.build import CostmapConfig, model_costmap
    from arte.mapping import GridMap, GridMapConfig
    from arte.mapping.synthetic import DemoTerrain, LidarModel, sample_surface
    from arte.pipeline import make_model  # in both trees (its home moved in issue 23)
    from arte.pipeline.config import ArteConfig

    def sha(*arrays):
        h = hashlib.sha256()
        for a in arrays:
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]

    out = {}
    rng = np.random.default_rng(0)
    pts = sample_surface(DemoTerrain(0), 1_000_000, (-10.5, 10.5, -10.5, 10.5), rng, 0.01)
    g = GridMap(GridMapConfig())
    g.move_to((0.33, -0.71))
    g.insert(pts)
    out["insert_1M"] = sha(g._acc, g._zmax, g._dirty, g._counts, g._ev)
    cfg = ArteConfig(method="eru")
    g = GridMap(cfg.map, robot_z=0.6)
    torch.manual_seed(1)
    model = make_model(cfg)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    model.eval()
    for k, (pose, local) in enumerate(_scans(DemoTerrain(0, size_m=40.0), 20, LidarModel())):
        x, y, z = pose.position
        g.move_to((x, y, z - 0.6))
        g.insert((local + np.array([x, y, z], np.float32)).astype(np.float32), origin=(x, y, z))
        if k % 4 == 3:
            lay = g.layers()
            cn, lethal = g.nature_cost(lay), g.constraint_mask(lay)
            for name, cc in (("default", cfg.costmap), ("stride1", CostmapConfig(stride_m=0.05)),
                             ("headings3", CostmapConfig(headings_rad=(0.0, 0.7, 2.0)))):
                c = model_costmap(model, cn, lay.known, lethal, g.spec, cc)
                out[f"costmap_{name}_{k}"] = sha(c.cost, c.uncertainty, c.lethal, c.unknown)
    out["drive_map"] = sha(g._acc, g._zmax, g._ev, g._last, np.array([g.rays_walked]))
print(json.dumps(out))
"""


def _before_src(base: str, tmp: Path) -> Path:
    """The old tree's `src`: BASE itself if it is a directory, else exported from git."""
    if Path(base, "src").is_dir():
        return Path(base, "src").resolve()
    archive = subprocess.run(["git", "archive", base, "src"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
    return tmp / "src"


def _child(src: Path, task: str, cycles: int) -> dict[str, object]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    load = os.getloadavg()[0]
    res = subprocess.run(
        [sys.executable, "-c", CHILD, task, str(cycles)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["load_avg_1min"] = round((load + os.getloadavg()[0]) / 2, 2)
    return out


def _f(row: dict[str, object], key: str) -> float:
    """A figure of a row (NaN where the run has none, e.g. no learning step)."""
    v = row.get(key)
    return float(v) if isinstance(v, int | float) else math.nan


def main() -> None:
    base = sys.argv[1] if len(sys.argv) > 1 else "d845d2c"
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    cycles = int(sys.argv[3]) if len(sys.argv) > 3 else 60
    out_path = sys.argv[4] if len(sys.argv) > 4 else None
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"before": _before_src(base, Path(tmp)), "after": Path("src").resolve()}
        bits = {name: _child(src, "bits", 0) for name, src in trees.items()}
        same = {
            k: bits["before"][k] == bits["after"][k] for k in bits["before"] if k != "load_avg_1min"
        }
        print(f"bits equal: {all(same.values())} ({sum(same.values())} / {len(same)} checks)")
        rows: list[dict[str, object]] = []
        for r in range(rounds):
            order = list(trees) if r % 2 == 0 else list(reversed(list(trees)))
            for name in order:
                for task in ("mapping", "cycle"):
                    row = {"round": r + 1, "code": name, "task": task}
                    row.update(_child(trees[name], task, cycles))
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    print(
        "\nround code   | insert Mpts/s  ref Mpts/s  ratio | cycle p50 / p95  costmap p50 / p95"
        "  layers p50  learning p50 | ref costmap p50 | load (mapping, cycle)"
    )
    by = {(r["round"], r["code"], r["task"]): r for r in rows}
    for r in range(1, rounds + 1):
        for name in trees:
            m, c = by[(r, name, "mapping")], by[(r, name, "cycle")]
            print(
                f"{r:5d} {name:6s} | {_f(m, 'points_per_s') / 1e6:13.1f} "
                f"{_f(m, 'reference_points_per_s') / 1e6:11.1f} {_f(m, 'ratio'):6.2f} | "
                f"{_f(c, 'cycle_p50_ms'):9.1f} / {_f(c, 'cycle_p95_ms'):5.1f} "
                f"{_f(c, 'costmap_p50_ms'):11.1f} / {_f(c, 'costmap_p95_ms'):5.1f} "
                f"{_f(c, 'map_layers_p50_ms'):11.1f} {_f(c, 'learning_p50_ms'):13.1f} | "
                f"{_f(c, 'reference_costmap_p50_ms'):15.1f} | "
                f"{m['load_avg_1min']}, {c['load_avg_1min']}"
            )
    if out_path:
        Path(out_path).write_text(json.dumps({"bits": bits, "same": same, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
