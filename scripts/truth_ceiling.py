"""What the reference could learn of a world's labels if it saw what the LiDAR does not (issue 30).

For the cached sample sets of one env / condition / seeds (`arte sim benchmark` writes them), the
held-out-by-seed Spearman of the gradient-boosted reference (`benchmark_learnability`'s
settings) on: the patches (the check's figure); the simulator's truth at each sample's place
(the hidden surface, collision minus visible height, in a 0.6 m square; the ground and
vegetation fractions there; hidden stones); the true class fractions only; and the patches
with one true ground fraction added, to name the class whose look the patches miss. Then, per
(majority ground, bare or vegetated), the label's and the held-out prediction's medians, and
the held-out AUC of each ground against the base ground from the patches (bare samples).
A diagnostic: the truth never feeds the loop or the check.

Usage: `python scripts/truth_ceiling.py env condition seeds [cache]`, e.g.
`python scripts/truth_ceiling.py env1 offline 0,1,2,3,4 runs/cache`."""

from __future__ import annotations

import sys
from collections.abc import Callable

import numpy as np
from scipy.stats import spearmanr
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.metrics import roc_auc_score

from arte.experiments.benchmark_learnability import _regressor
from arte.experiments.reference import patch_features
from arte.runners.samples import SampleSet, cache_path, load_set
from arte.sim.envs import get_env
from arte.sim.terrain import Terrain, generate_terrain

HALF_M = 0.3  # the square around a sample's place: about the robot's wheel footprint


def truth_features(t: Terrain, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
    """(B, 3 + G + V + 1): hidden surface std and max, stones within 0.4 m, then the ground
    fractions, the vegetation fractions and the bare fraction in the square."""
    g_n, v_n = len(t.params.grounds), len(t.params.vegetations)
    hidden = t.height - t.smooth_height
    offs = np.linspace(-HALF_M, HALF_M, 7)
    ox, oy = (a.ravel() for a in np.meshgrid(offs, offs))
    out = []
    for x, y in zip(wx, wy, strict=True):
        r, c = t.nearest_index(x + ox, y + oy)
        d = hidden[r, c]
        near = np.hypot(t.stones[:, 0] - x, t.stones[:, 1] - y) < 0.4 if len(t.stones) else []
        g = np.bincount(t.ground[r, c].astype(int), minlength=g_n)[:g_n] / len(r)
        v = np.bincount(t.vegetation[r, c].astype(int) + 1, minlength=v_n + 1) / len(r)
        out.append([d.std(), np.abs(d).max(), float(np.sum(near)), *g, *v[1:], v[0]])
    return np.asarray(out, np.float32)


def main(env: str, condition: str, seeds: list[int], cache: str = "runs/cache") -> None:
    definition = get_env(env)
    params = definition.terrain_params(condition)
    x0, y0, yaw = definition.start
    sets: dict[int, SampleSet] = {}
    truth: dict[int, np.ndarray] = {}
    for s in seeds:
        sets[s] = load_set(cache_path(cache, env, condition, s, 500), env, condition, s)
        c, sn = np.cos(yaw), np.sin(yaw)
        ox, oy = sets[s].xy[:, 0], sets[s].xy[:, 1]  # odometry: the start pose is its origin
        wx, wy = x0 + c * ox - sn * oy, y0 + sn * ox + c * oy
        truth[s] = truth_features(generate_terrain(params, s), wx, wy)
    feats = {s: patch_features(sets[s].patches) for s in seeds}
    g_n = len(params.grounds)
    classes = slice(3, None)

    def held_out(feat: Callable[[int], np.ndarray]) -> tuple[float, dict[int, np.ndarray]]:
        rho, pred = [], {}
        for test in seeds:
            train = [s for s in seeds if s != test]
            reg = _regressor(0).fit(
                np.concatenate([feat(s) for s in train]),
                np.concatenate([sets[s].costs for s in train]),
            )
            pred[test] = reg.predict(feat(test))
            rho.append(spearmanr(pred[test], sets[test].costs)[0])
        return float(np.mean(rho)), pred

    print(f"{env} {condition}, seeds {seeds}: held-out Spearman")
    rho, pred = held_out(lambda s: feats[s])
    print(f"  patches (the check's figure)        {rho:.2f}")
    print(f"  the truth at the place              {held_out(lambda s: truth[s])[0]:.2f}")
    print(
        f"  the true class fractions only       {held_out(lambda s: truth[s][:, classes])[0]:.2f}"
    )
    for i, g in enumerate(params.grounds):
        k = 3 + i
        r = held_out(lambda s, k=k: np.concatenate([feats[s], truth[s][:, [k]]], 1))[0]
        print(f"  patches + the true {g.name:8s} fraction {r:.2f}")

    t_all = np.concatenate([truth[s] for s in seeds])
    y_all = np.concatenate([sets[s].costs for s in seeds])
    p_all = np.concatenate([pred[s] for s in seeds])
    x_all = np.concatenate([feats[s] for s in seeds])
    seed_of = np.concatenate([np.full(len(sets[s].costs), s) for s in seeds])
    ground = t_all[:, 3 : 3 + g_n].argmax(1)
    bare = t_all[:, -1] > 0.95
    print("  by majority ground: n, label median, held-out prediction median")
    for i, g in enumerate(params.grounds):
        for name, m in (("bare", bare), ("vegetated", ~bare)):
            sel = (ground == i) & m
            if sel.sum() >= 30:
                print(f"    {g.name:8s} {name:9s} {int(sel.sum()):5d} "
                      f"{np.median(y_all[sel]):.2f} {np.median(p_all[sel]):.2f}")  # fmt: skip
    base = [g.name for g in params.grounds].index(params.base_ground)
    for i, g in enumerate(params.grounds):
        sel = ((ground == i) | (ground == base)) & bare
        if i == base or np.sum(sel & (ground == i)) < 30:
            continue
        aucs = []
        for test in seeds:
            tr, te = sel & (seed_of != test), sel & (seed_of == test)
            clf = HistGradientBoostingClassifier(max_iter=200, random_state=0)
            clf.fit(x_all[tr], ground[tr] == i)
            aucs.append(roc_auc_score(ground[te] == i, clf.predict_proba(x_all[te])[:, 1]))
        print(f"  bare {g.name} against bare {params.base_ground}: AUC by held-out seed "
              f"{', '.join(f'{a:.2f}' for a in aucs)}")  # fmt: skip


if __name__ == "__main__":
    args = sys.argv[1:]
    main(args[0], args[1], [int(s) for s in args[2].split(",")], *args[3:4])
