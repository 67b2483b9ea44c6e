"""Scratch lab for issue 29: what limits online adaptation (settings chosen on seeds 0-4 only).

    python scripts/adapt_lab.py env1 0,1,2,3 'name=base' 'name=it10,iterations=10' ...

Each argument after the seeds is one setting, `key=value` pairs: iterations, lr, optimizer
(sgd|adam), views (0|1: train on the far views too), memory (capacity), seedmem (0|1: the memory
starts with the offline samples), width (model width), epochs (Off epochs), sigma (label_sigma),
method (ft|er|mir|eru), lam, tau, init (off|random: start from the Off model or untrained),
rehearse (same|er: the replay steps retrieve as the learner does, or at random),
fit (epochs over the whole online set instead of the stream: the ceiling). For every data seed s: Off on offline s, the learner on the
online stream s, scored on seed s + 1 (held out): Spearman online/offline, and the median
predicted cost (class scale) of the held-out online samples per route band.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

import numpy as np
import torch

from arte.experiments.reference import fit_reference
from arte.learning import make_learner
from arte.metrics.stats import spearman
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import make_model, samples_to_tensors, train_offline
from arte.runners.samples import collect_sets
from arte.sim import make_world

BANDS = (("S", -99.0, -7.0), ("bS", -7.0, -3.0), ("road", -3.0, 3.0), ("bN", 3.0, 7.0),
         ("N", 7.0, 99.0))  # fmt: skip
COUNTS = (0, 100, 500)
_Y: dict[tuple[str, str, int], np.ndarray] = {}


def band_of(env: str, cond: str, seed: int, xy: np.ndarray) -> np.ndarray:
    key = (env, cond, seed)
    if key not in _Y:
        w = make_world(env, cond, seed)
        _Y[key] = w.odom_origin.transform_points(np.column_stack([xy, np.zeros(len(xy))]))[:, 1]
    y = _Y[key]
    out = np.full(y.shape, -1)
    for i, (_, lo, hi) in enumerate(BANDS):
        out[(y >= lo) & (y < hi)] = i
    return out


def parse(arg: str) -> dict[str, str]:
    return dict(kv.split("=", 1) for kv in arg.split(","))


def run(env: str, seed: int, st: dict[str, str]) -> list[dict[str, float]]:
    sets = collect_sets([env], ["offline", "online"], [seed, seed + 1], 500, "runs/cache")
    off_set, stream = sets[(env, "offline", seed)], sets[(env, "online", seed)]
    test = {c: sets[(env, c, seed + 1)] for c in ("online", "offline")}
    views = st.get("views", "0") == "1"
    width = int(st.get("width", "32"))
    base = ArteConfig(seed=seed, model_width=width)
    offc = dataclasses.replace(base.offline, epochs=int(st.get("epochs", "30")))
    sigma = float(st.get("sigma", str(base.ocl.label_sigma)))
    ocl = dataclasses.replace(
        base.ocl,
        lr=float(st.get("lr", str(base.ocl.lr))),
        iterations=int(st.get("iterations", "1")),
        memory_capacity=int(st.get("memory", str(base.ocl.memory_capacity))),
        memory_batch=int(st.get("mb", str(base.ocl.memory_batch))),
        mir_subsample=max(int(st.get("mb", "10")) * 3, base.ocl.mir_subsample),
        label_sigma=sigma,
        eru_lambda=float(st.get("lam", str(base.ocl.eru_lambda))),
        eru_tau=float(st.get("tau", str(base.ocl.eru_tau))),
    )
    cfg = dataclasses.replace(base, offline=dataclasses.replace(offc, label_sigma=sigma), ocl=ocl)
    off_samples = off_set.to_samples()
    if not views:
        off_samples = [s._replace(views=()) for s in off_samples]
    off = train_offline(off_samples, cfg)
    model = make_model(cfg)
    if st.get("init", "off") == "off":  # init=random: the same net, never trained offline
        model.load_state_dict(off.model_state)
    n = stream.patches.shape[-1]
    learner = make_learner(st.get("method", "eru"), model, (3, n, n), 10, ocl, seed)
    if st.get("optimizer", "sgd") == "adam":
        learner.optimizer = torch.optim.Adam(learner._params, lr=float(st.get("lr", "1e-3")))
    if st.get("seedmem", "0") == "1":
        x0, y0 = samples_to_tensors(off_samples, off.bins, views=views)
        for i in range(0, len(x0), 10):
            learner.memory.update(x0[i : i + 10], y0[i : i + 10])
    samples = stream.to_samples()
    if not views:
        samples = [s._replace(views=()) for s in samples]
    if "fit" in st:  # the ceiling: Off fine-tuned on the whole online set for `fit` epochs
        from arte.learning.learners import Offline

        xa, ya = samples_to_tensors(
            [q if views else q._replace(views=()) for q in stream.to_samples()], off.bins
        )
        fitter = Offline(
            learner.model, (3, n, n), 10,
            dataclasses.replace(cfg.offline, epochs=int(st["fit"])), seed,
        )  # fmt: skip
        fitter.fit(xa, ya)
    tb = band_of(env, "online", seed + 1, test["online"].xy)
    rows = []
    fed = 0
    for count in COUNTS:
        while "fit" not in st and fed < min(count, len(samples)):
            batch = samples[fed : fed + 10]
            x, y = samples_to_tensors(batch, off.bins, views=views)
            learner.observe(x, y)
            for _ in range(int(st.get("memreplay", "0"))):  # steps on memory samples only
                mx, my = learner.memory.sample(int(st.get("mrb", "40")))
                if st.get("rehearse", "same") == "er":  # random retrieval between arrivals
                    kept = learner._retrieve
                    learner._retrieve = lambda _x, _y: learner.memory.sample(ocl.memory_batch)
                    learner.rehearse(mx, my)
                    learner._retrieve = kept
                else:
                    learner.rehearse(mx, my)
            fed += len(batch)
        row: dict[str, float] = {"n": count}
        for cond, t in test.items():
            p = learner.predict_proba(torch.from_numpy(t.patches.astype(np.float32))).numpy()
            cost = off.bins.expected_cost(p)
            row[cond] = spearman(cost, t.costs)
            if cond == "online":
                for i, (name, _, _) in enumerate(BANDS):
                    m = tb == i
                    row[name] = float(np.median(cost[m])) if m.sum() >= 5 else float("nan")
                row["ent"] = float(
                    (-(p * np.log(np.clip(p, 1e-9, 1))).sum(1) / np.log(p.shape[1])).mean()
                )
                vp, owner, _ = t.views()
                if len(vp):
                    pv = learner.predict_proba(torch.from_numpy(vp.astype(np.float32))).numpy()
                    cv = off.bins.expected_cost(pv)
                    row["views"] = spearman(cv, t.costs[owner])
                    vb = tb[owner]
                    for i, (name, _, _) in enumerate(BANDS):
                        m = vb == i
                        row["v" + name] = float(np.median(cv[m])) if m.sum() >= 5 else float("nan")
        if count >= 20:
            m = min(count, len(samples))
            row["ref"] = fit_reference(
                stream.patches[:m], stream.costs[:m], test["online"].patches,
                test["online"].costs, seed=seed,
            ).spearman  # fmt: skip
        rows.append(row)
    return rows


def main() -> None:
    env = sys.argv[1]
    seeds = [int(s) for s in sys.argv[2].split(",")]
    torch.set_num_threads(int(os.environ.get("ARTE_LAB_THREADS", "1")))
    for arg in sys.argv[3:]:
        st = parse(arg)
        t0 = time.perf_counter()
        per = [run(env, s, st) for s in seeds]
        keys = ["online", "offline", "ref", "ent", "views", "S", "bS", "road", "bN", "N",
                "vS", "vbS", "vroad", "vbN", "vN"]  # fmt: skip
        print(f"## {env} {st.get('name', arg)}  ({time.perf_counter() - t0:.0f} s)")
        for i, count in enumerate(COUNTS):
            cells = []
            for k in keys:
                v = [r[i].get(k, np.nan) for r in per]
                cells.append(f"{k} {np.nanmean(v):.2f}")
            print(f"  n={count}: " + "  ".join(cells))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
