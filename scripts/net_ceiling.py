"""What Π_θ's network can learn of one seed's online tour, trained as the Off model is (Adam 1e-3,
batch 32, the ordinal loss, far views included) but on the online samples, from scratch, and
scored on the next seed's online tour (held out by seed): the ceiling of the model class, set
against the loop's learner (`arte experiment adaptation`) and the gradient-boosted reference
(issue 30, docs/arte.md "MIR between arrivals").

    python scripts/net_ceiling.py env1 'm=base' 'm=base,mirror=0' 'm=p,stats=max+mean+std' ...

Each argument is one setting: m (base: the project's WheelPatchNet; p: the same design written
here, with the wheel statistics `stats` of max, mean, std, min joined by +, `depth` per-cell
layers, `cw` their width; mlp: a two-layer MLP on the reference's 45 patch statistics,
`reference.patch_features`), ep (epochs), lr, views (1 / 0: the far views as examples too),
mirror (1 / 0: `OfflineConfig.mirror`, each minibatch's patches mirrored left to right at
random; default the loop's, 1). Data seeds 0-3, each scored on the next.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import torch
from torch import nn

from arte.experiments.reference import patch_features
from arte.learning.learners import Offline
from arte.metrics.stats import spearman
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import class_probabilities, make_model, samples_to_tensors
from arte.runners.samples import cache_path, load_set
from arte.supervision.cost import CostBins


class Pooled(nn.Module):
    """WheelPatchNet's "pooled" design with other wheel statistics: per-cell layers, each
    wheel's statistics of the cell features, the four wheels joined, two layers to K logits."""

    def __init__(
        self, stats: tuple[str, ...], cw: int = 32, w: int = 32, k: int = 10, depth: int = 1,
        n: int = 10,
    ) -> None:  # fmt: skip
        super().__init__()
        self.stats, self.h = stats, n // 2
        layers: list[nn.Module] = [nn.Linear(3, cw), nn.ReLU()]
        for _ in range(depth - 1):
            layers += [nn.Linear(cw, cw), nn.ReLU()]
        self.cell = nn.Sequential(*layers)
        self.pair = nn.Linear(4 * cw * len(stats), 2 * w)
        self.head = nn.Sequential(
            nn.ReLU(), nn.Linear(2 * w, 2 * w), nn.ReLU(), nn.Linear(2 * w, k)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h = x.shape[0], x.shape[1], self.h
        f = self.cell(x.reshape(b, c, 2, h, 2, h).permute(0, 2, 4, 3, 5, 1).reshape(b, 4, h * h, c))
        pooled = {
            "max": lambda: f.amax(2),
            "mean": lambda: f.mean(2),
            "std": lambda: (f.var(2, unbiased=False) + 1e-6).sqrt(),
            "min": lambda: f.amin(2),
        }
        e = torch.cat([pooled[s]() for s in self.stats], 2).reshape(b, -1)
        return self.head(self.pair(e))


class StatMLP(nn.Module):
    """Two hidden layers of `w` on the reference's 45 patch statistics (per wheel and whole
    patch mean, max and std of each channel): is it the features or the learning that the
    network lacks against the gradient-boosted reference?"""

    def __init__(self, k: int = 10, w: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(45, w), nn.ReLU(), nn.Linear(w, w), nn.ReLU(), nn.Linear(w, k)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(torch.from_numpy(patch_features(x.detach().numpy())[:, :45]))


def run(env: str, st: dict[str, str], s: int) -> float:
    off = load_set(cache_path("runs/cache", env, "offline", s, 500), env, "offline", s)
    tr = load_set(cache_path("runs/cache", env, "online", s, 500), env, "online", s)
    te = load_set(cache_path("runs/cache", env, "online", s + 1, 500), env, "online", s + 1)
    bins = CostBins.fit(list(off.costs), 10)
    cfg = ArteConfig(seed=s)
    oc = dataclasses.replace(
        cfg.offline,
        epochs=int(st.get("ep", "30")),
        lr=float(st.get("lr", "1e-3")),
        mirror=st.get("mirror", "1") == "1",
    )
    x, y = samples_to_tensors(tr.to_samples(), bins, views=st.get("views", "1") == "1")
    torch.manual_seed(s)
    model: nn.Module
    if st.get("m", "base") == "base":
        model = make_model(cfg)
    elif st["m"] == "mlp":
        model = StatMLP()
    else:
        model = Pooled(
            tuple(st["stats"].split("+")), depth=int(st.get("depth", "1")),
            cw=int(st.get("cw", "32")),
        )  # fmt: skip
    Offline(model, (3, 10, 10), 10, oc, seed=s).fit(x, y)
    cost = bins.expected_cost(class_probabilities(model, te.patches.astype(np.float32)))
    return spearman(cost, te.costs)


def main() -> None:
    env = sys.argv[1]
    torch.set_num_threads(1)
    for arg in sys.argv[2:]:
        st = dict(kv.split("=", 1) for kv in arg.split(",")) if arg else {}
        r = [run(env, st, s) for s in (0, 1, 2, 3)]
        print(f"{env} {arg}: held-out online Spearman {np.mean(r):.2f} {np.round(r, 2)}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
