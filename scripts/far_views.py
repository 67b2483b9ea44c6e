"""What the far views hold: can a model of C_n price places seen from range (issue 29)?

For the cached sample sets of one env (500 samples a set, the given seeds), held out by seed
(train on seed s, test on seed s + 1): a gradient-boosted reference (`fit_reference`'s
features) trained on the close patches and their far views, scored on the test seed's close
patches and on its views by range band: Spearman with C_r, and each route band's median
prediction (road |y| <= 3 m, beside the road 3-7 m, the detour bands |y| >= 7 m, by the
sample's true world position: the simulator's truth, for this analysis only). Then AUC of a
gradient-boosted classifier telling the road from each other band, on close patches and on
views.

    python scripts/far_views.py env1 online 0,1,2,3,4
"""

from __future__ import annotations

import sys

import numpy as np

from arte.experiments.reference import patch_features
from arte.metrics.stats import spearman
from arte.runners.samples import SampleSet, collect_sets
from arte.sim import make_world

BANDS = (("south", -99.0, -7.0), ("beside S", -7.0, -3.0), ("road", -3.0, 3.0),
         ("beside N", 3.0, 7.0), ("north", 7.0, 99.0))  # fmt: skip
RANGES = (("close", 0.0, 3.0), ("3-4.5", 3.0, 4.5), ("4.5-6", 4.5, 6.0), ("6-8", 6.0, 8.0))


def world_y(s: SampleSet, env: str, cond: str) -> np.ndarray:
    world = make_world(env, cond, s.seed)
    xy = world.odom_origin.transform_points(np.column_stack([s.xy, np.zeros(len(s.xy))]))
    return xy[:, 1]


def band_index(y: np.ndarray) -> np.ndarray:
    out = np.full(y.shape, -1)
    for i, (_, lo, hi) in enumerate(BANDS):
        out[(y >= lo) & (y < hi)] = i
    return out


def examples(s: SampleSet, y_world: np.ndarray) -> tuple[np.ndarray, ...]:
    """(patches, costs, band, range) of the close patches then every view."""
    vp, owner, vr = s.views()
    patches = np.concatenate([s.patches, vp])
    costs = np.concatenate([s.costs, s.costs[owner]])
    bands = band_index(np.concatenate([y_world, y_world[owner]]))
    ranges = np.concatenate([np.zeros(len(s.costs)), vr])
    return patches, costs, bands, ranges


def main(env: str, cond: str, seeds: list[int]) -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor
    from sklearn.metrics import roc_auc_score

    sets = collect_sets([env], [cond], seeds, 500, "runs/cache")
    data = {s: examples(sets[(env, cond, s)], world_y(sets[(env, cond, s)], env, cond))
            for s in seeds}  # fmt: skip
    print(f"# {env} {cond}: held out by seed (train s, test s + 1), seeds {seeds}\n")
    print("| train -> test | range | n | Spearman | " + " | ".join(b[0] for b in BANDS)
          + " | true: " + " / ".join(b[0] for b in BANDS) + " |")  # fmt: skip
    print("|---|---|---|---|" + "---|" * len(BANDS) + "---|")
    aucs: dict[tuple[str, str], list[float]] = {}
    for a, b in zip(seeds[:-1], seeds[1:], strict=True):
        xa, ca, ba, _ = data[a]
        xb, cb, bb, rb = data[b]
        fa, fb = patch_features(xa), patch_features(xb)
        reg = HistGradientBoostingRegressor(max_iter=200, random_state=a).fit(fa, ca)
        pred = reg.predict(fb)
        for name, lo, hi in RANGES:
            m = (rb >= lo) & (rb < hi)
            med = [np.median(pred[m & (bb == i)]) if (m & (bb == i)).sum() >= 5 else np.nan
                   for i in range(len(BANDS))]  # fmt: skip
            true = [np.median(cb[m & (bb == i)]) if (m & (bb == i)).sum() >= 5 else np.nan
                    for i in range(len(BANDS))]  # fmt: skip
            print(f"| {a} -> {b} | {name} | {int(m.sum())} | {spearman(pred[m], cb[m]):.2f} | "
                  + " | ".join(f"{v:.2f}" for v in med) + " | "
                  + " / ".join(f"{v:.2f}" for v in true) + " |")  # fmt: skip
        road = 2
        for other in (1, 3, 0, 4):
            ka = (ba == road) | (ba == other)
            clf = HistGradientBoostingClassifier(max_iter=200, random_state=a)
            clf.fit(fa[ka], (ba[ka] == road).astype(int))
            for name, lo, hi in RANGES:
                kb = ((bb == road) | (bb == other)) & (rb >= lo) & (rb < hi)
                yb = (bb[kb] == road).astype(int)
                if yb.min(initial=1) == yb.max(initial=0):
                    continue
                auc = roc_auc_score(yb, clf.predict_proba(fb[kb])[:, 1])
                aucs.setdefault((BANDS[other][0], name), []).append(float(auc))
    print("\nHeld-out AUC, road against each band (mean over the seed pairs, n pairs):\n")
    print("| band | " + " | ".join(r[0] for r in RANGES) + " |")
    print("|---|" + "---|" * len(RANGES))
    for other in ("beside N", "beside S", "north", "south"):
        cells = []
        for name, _, _ in RANGES:
            v = aucs.get((other, name), [])
            cells.append(f"{np.mean(v):.2f} (n={len(v)})" if v else "–")
        print(f"| road vs {other} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(
        sys.argv[1] if len(sys.argv) > 1 else "env1",
        sys.argv[2] if len(sys.argv) > 2 else "online",
        [int(v) for v in (sys.argv[3] if len(sys.argv) > 3 else "0,1,2,3,4").split(",")],
    )
