"""Issue 22 item 4: the Off model against the gradient-boosted reference, held out by seed.

For each env, train on the offline tour of seed s, score the Spearman of the expected cost
with C_r on the offline tour of seed s + 1 (and the reference trained on the same samples).
Variants of the model (input scaling, architecture, loss) are compared on selection seeds;
the chosen one is confirmed on other seeds.

    python scripts/off_model.py --pairs 0:1 --variants base,std,pool,pool_std,soft
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from arte.experiments.reference import fit_reference
from arte.metrics.stats import spearman
from arte.runners.samples import collect_sets
from arte.supervision.cost import CostBins


class Std(nn.Module):
    def __init__(self, mu: np.ndarray, sd: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("mu", torch.tensor(mu, dtype=torch.float32).view(1, -1, 1, 1))
        self.register_buffer("sd", torch.tensor(sd, dtype=torch.float32).view(1, -1, 1, 1))

    def forward(self, x):
        return (x - self.mu) / self.sd


class Base(nn.Module):
    """WheelPatchNet's architecture (strided 5x5 conv per wheel, 2x2 combination)."""

    def __init__(self, k, width=32, n=10):
        super().__init__()
        w = n // 2
        self.f = nn.Sequential(
            nn.Conv2d(3, width, w, stride=w),
            nn.ReLU(),
            nn.Conv2d(width, width, 1),
            nn.ReLU(),
            nn.Conv2d(width, 2 * width, 2),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, 1),
            nn.ReLU(),
            nn.Conv2d(2 * width, k, 1),
        )

    def forward(self, x):
        return self.f(x).flatten(1)


class Pool(nn.Module):
    """Per-cell features (3x3 valid conv), max- and mean-pooled over each wheel's window."""

    def __init__(self, k, width=32, n=10, kernel=3, cell=None, single=False):
        super().__init__()
        self.w = n // 2
        cw = cell or width
        self.cell = (
            nn.Sequential(nn.Conv2d(3, cw, kernel), nn.ReLU())
            if single
            else nn.Sequential(nn.Conv2d(3, cw, kernel), nn.ReLU(), nn.Conv2d(cw, cw, 1), nn.ReLU())
        )
        self.proj = nn.Sequential(nn.Conv2d(2 * cw, width, 1), nn.ReLU()) if cell else nn.Identity()
        width = width // 2 if cell else width
        self.head = nn.Sequential(
            nn.Conv2d(2 * width, 2 * width, 2),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, 1),
            nn.ReLU(),
            nn.Conv2d(2 * width, k, 1),
        )

    def wheel(self, x):  # (B, 3, 5, 5) -> (B, 2w, 1, 1)
        e = self.cell(x)
        return self.proj(torch.cat([F.adaptive_max_pool2d(e, 1), F.adaptive_avg_pool2d(e, 1)], 1))

    def forward(self, x):
        w = self.w
        q = [
            self.wheel(x[:, :, r * w : (r + 1) * w, c * w : (c + 1) * w])
            for r in (0, 1)
            for c in (0, 1)
        ]
        top = torch.cat([q[0], q[1]], 3)
        bot = torch.cat([q[2], q[3]], 3)
        return self.head(torch.cat([top, bot], 2)).flatten(1)


def train(model, x, y, k, soft=0.0, epochs=30, lr=1e-3, bs=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    cls = torch.arange(k, dtype=torch.float32)
    for _ in range(epochs):
        perm = torch.randperm(len(y), generator=g)
        for i in range(0, len(y), bs):
            idx = perm[i : i + bs]
            logits = model(x[idx])
            if soft > 0:
                t = torch.softmax(-((cls[None] - y[idx, None].float()) ** 2) / (2 * soft**2), 1)
                loss = -(t * F.log_softmax(logits, 1)).sum(1).mean()
            else:
                loss = F.cross_entropy(logits, y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    return model


def run(variant, xtr, ytr, xte, yte_cost, bins, seed):
    k = bins.k
    torch.manual_seed(seed)
    width = 64 if "wide" in variant else 32
    if "pool1s8" in variant:
        net = Pool(k, 8, kernel=1, single=True)
    elif "pool1s16" in variant:
        net = Pool(k, 16, kernel=1, single=True)
    elif "pool1s" in variant:
        net = Pool(k, width, kernel=1, single=True)
    elif "pool1n" in variant:
        net = Pool(k, width, kernel=1, cell=16)
    elif "pool1" in variant:
        net = Pool(k, width, kernel=1)
    elif "pool" in variant:
        net = Pool(k, width)
    else:
        net = Base(k, width)
    if "std" in variant:
        mu = xtr.mean(axis=(0, 2, 3))
        sd = xtr.std(axis=(0, 2, 3)) + 1e-3
        net = nn.Sequential(Std(mu, sd), net)
    soft = 1.0 if "soft" in variant else 0.0
    epochs = 60 if "long" in variant else 30
    x = torch.from_numpy(xtr)
    y = torch.from_numpy(bins.classify(ytr).astype(np.int64))
    train(net, x, y, k, soft=soft, epochs=epochs, seed=seed)
    net.eval()
    with torch.no_grad():
        p = torch.softmax(net(torch.from_numpy(xte)), 1).numpy()
    return spearman(bins.expected_cost(p), yte_cost)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="env1,env2,env3")
    ap.add_argument("--pairs", default="0:1")
    ap.add_argument("--variants", default="base,std,pool,pool_std,soft,std_soft")
    ap.add_argument("--cache", default="runs/cache")
    ap.add_argument("--cond", default="offline")
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(1)
    variants = a.variants.split(",")
    pairs = [tuple(int(v) for v in p.split(":")) for p in a.pairs.split(",")]
    ratios = {v: [] for v in variants}
    for env in a.envs.split(","):
        for tr, te in pairs:
            sets = collect_sets([env], [a.cond], [tr, te], 500, a.cache)
            s_tr, s_te = sets[(env, a.cond, tr)], sets[(env, a.cond, te)]
            xtr = np.ascontiguousarray(s_tr.patches, np.float32)
            xte = np.ascontiguousarray(s_te.patches, np.float32)
            bins = CostBins.fit(s_tr.costs, 10)
            ref = fit_reference(xtr, s_tr.costs, xte, s_te.costs, seed=tr).spearman
            row = [f"{env} {a.cond} {tr}->{te} ref {ref:.3f}"]
            for v in variants:
                t0 = time.perf_counter()
                vals = [
                    run(v, xtr, s_tr.costs, xte, s_te.costs, bins, tr * 100 + r)
                    for r in range(a.repeats)
                ]
                m = float(np.mean(vals))
                ratios[v].append(m / ref)
                row.append(f"{v} {m:.3f} ({m / ref:.2f}x, {time.perf_counter() - t0:.0f}s)")
            print(" | ".join(row), flush=True)
    print(
        "mean ratio to the reference:", {v: round(float(np.mean(r)), 3) for v, r in ratios.items()}
    )


if __name__ == "__main__":
    main()
