"""Choose the online learners' SGD learning rate held out by seed (results/online_lr).

For each env, the Off model of seed 0 (500 offline samples) is loaded; each learner (FT, ER,
ERU) replays seed 0's 500 online samples one per cycle (50 steps of 10, the loop's batching) at
each rate, and is scored on seed 1's online tour (adaptation) and offline tour (forgetting):
Spearman of the expected cost with the felt cost, MAE on the class scale, and the spread (std)
of the expected cost over the held-out online samples (a flat costmap has none).

    .venv/bin/python scripts/online_lr.py --out results/online_lr
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from arte.experiments.table2 import model_accuracy
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.runners.samples import cached_offline_model, collect_sets
from arte.runners.tour import robot_geometry
from arte.sim import make_world


def spread(arte: Arte, data, bins) -> float:  # type: ignore[no-untyped-def]
    model = arte.model
    assert model is not None
    model.eval()
    with torch.no_grad():
        probs = torch.softmax(model(torch.from_numpy(np.asarray(data.patches, np.float32))), 1)
    model.train()
    return float(bins.expected_cost(probs.numpy()).std())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="env1,env2,env3")
    ap.add_argument("--lrs", default="0.1,0.03,0.01,0.003")
    ap.add_argument("--methods", default="ft,er,eru")
    ap.add_argument("--cache", default="runs/cache")
    ap.add_argument("--out", default="results/online_lr")
    a = ap.parse_args()
    rows = []
    for env in a.envs.split(","):
        world = make_world(env, "online", 0)
        base = replace(ArteConfig(method="eru", seed=0), robot=robot_geometry(world))
        configure_threads(base)
        off = cached_offline_model(env, 0, base, samples=500, cache_dir=a.cache, first=500)
        sets = collect_sets([env], ["offline", "online"], [0, 1], 500, a.cache)
        online, h_on, h_off = (sets[(env, c, s)] for c, s in (("online", 0), ("online", 1),
                                                               ("offline", 1)))

        def row(arte: Arte, method: str, lr: float | None) -> dict[str, object]:
            on, of = model_accuracy(arte, h_on, off.bins), model_accuracy(arte, h_off, off.bins)
            r = {"env": env, "method": method, "lr": lr, "online_spearman": on.spearman,
                 "online_mae": on.mae, "offline_spearman": of.spearman,
                 "offline_mae": of.mae, "online_spread": spread(arte, h_on, off.bins)}
            print(r, flush=True)
            return r

        arte = Arte(base, off)
        rows.append(row(arte, "off", None))
        arte.close()
        for method in a.methods.split(","):
            for lr in (float(x) for x in a.lrs.split(",")):
                cfg = replace(base, method=method, ocl=replace(base.ocl, lr=lr))
                arte = Arte(cfg, off)
                for sample in online.to_samples()[:500]:
                    arte.add_samples([sample])
                    arte.process()
                rows.append(row(arte, method, lr))
                arte.close()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "online_lr.json").write_text(json.dumps(rows, indent=1))
    keys = sorted({(str(r["method"]), r["lr"]) for r in rows}, key=lambda k: (k[0], -(k[1] or 0)))
    lines = ["# Online learning rate, held out by seed", "",
             "`.venv/bin/python scripts/online_lr.py --out results/online_lr` (see its docstring)."
             " Means over env1-3; Spearman with the felt cost of seed 1's tours (higher is better),"
             " MAE on the class scale (lower is better), spread: std of the expected cost over"
             " seed 1's online samples.", "",
             "| method | lr | online Spearman | offline Spearman | online MAE | offline MAE |"
             " spread |", "|---|---|---|---|---|---|---|"]
    for m, lr in keys:
        sel = [r for r in rows if r["method"] == m and r["lr"] == lr]
        def mean(k: str) -> float:
            return float(np.mean([float(r[k]) for r in sel]))  # type: ignore[arg-type]
        lines.append(f"| {m} | {lr if lr is not None else '-'} | {mean('online_spearman'):.3f} |"
                     f" {mean('offline_spearman'):.3f} | {mean('online_mae'):.3f} |"
                     f" {mean('offline_mae'):.3f} | {mean('online_spread'):.3f} |")
    (out / "online_lr.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
