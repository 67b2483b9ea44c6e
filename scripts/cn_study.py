"""Issue 22's C_n study: which map features, at which window, carry what the wheels feel.

Collects the roaming tour of `drive.collect_offline` (the samples a robot gets, odometry frame)
and, for each sample, cuts wheel windows of candidate feature maps from the map as it was
before the robot got there (the generator's own lookback rule), plus the raw IMU and pose
track (so the label can be recomputed over another travel window) and the simulator's true
surface under the wheels (for scoring the features only). Then scores the candidates with the
gradient-boosted reference held out by seed.

    python scripts/cn_study.py collect --env env1 --condition offline --seed 0 --out runs/cn
    python scripts/cn_study.py score --dir runs/cn --train 0,1 --test 2

The truth is read for the comparison table only; nothing of it reaches ARTE.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

R_SCALES = (1, 2, 3, 5)  # plane-fit half-windows in cells: 0.15, 0.25, 0.35, 0.55 m at 0.05 m
WIN = 10  # cells of each stored wheel window (0.5 m); the 5-cell patch is its centre [3:8]


def channels(layers, z_ref: float) -> tuple[list[str], np.ndarray]:
    from arte.mapping import _kernels as k

    names = ["height", "cell_slope", "cell_rough", "count", "veg"]
    h = layers.height
    ground = layers.elevation - h
    chans = [h, layers.slope, layers.roughness, layers.count, layers.max_height - ground]
    e = np.ascontiguousarray(layers.elevation, np.float32)
    for r in R_SCALES:
        s = np.empty_like(e)
        q = np.empty_like(e)
        k.plane_fit(e, z_ref, r, max(3, ((2 * r + 1) ** 2) // 2), layers.spec.resolution_m, s, q, 2)
        chans += [s, q]
        names += [f"pf{r}_slope", f"pf{r}_rough"]
    stack = np.stack(chans).astype(np.float32)
    return names, stack


def cut(stack: np.ndarray, spec, wheels: np.ndarray) -> tuple[np.ndarray, float]:
    c, hh, ww = stack.shape
    out = np.full((4, c, WIN, WIN), np.nan, np.float32)
    rc = spec.world_to_index(wheels)
    for q in range(4):
        r0 = int(rc[q, 0]) - WIN // 2
        c0 = int(rc[q, 1]) - WIN // 2
        rs0, rs1 = max(r0, 0), min(r0 + WIN, hh)
        cs0, cs1 = max(c0, 0), min(c0 + WIN, ww)
        if rs0 < rs1 and cs0 < cs1:
            out[q, :, rs0 - r0 : rs1 - r0, cs0 - c0 : cs1 - c0] = stack[:, rs0:rs1, cs0:cs1]
    return out, 0.0


def true_surface(terrain, wxy: np.ndarray) -> np.ndarray:
    """(4, 4): per wheel, the true visible surface's plane-fit residual RMS at 0.25 and 0.55 m
    and the 0.3 m high-pass RMS along 0.5 m of the wheel's track (heading ignored: a square)."""
    out = np.zeros((4, 3), np.float64)
    for q in range(4):
        x, y = wxy[q]
        for t, half in enumerate((0.125, 0.275)):
            g = np.arange(-half, half + 1e-9, 0.02)
            gx, gy = np.meshgrid(x + g, y + g)
            z = terrain.height_at(gx.ravel(), gy.ravel())
            a = np.c_[gx.ravel() - x, gy.ravel() - y, np.ones(z.size)]
            coef, *_ = np.linalg.lstsq(a, z, rcond=None)
            out[q, t] = float(np.sqrt(np.mean((z - a @ coef) ** 2)))
        g = np.arange(-0.25, 0.2501, 0.02)
        gx, gy = np.meshgrid(x + g, y + g)
        z = terrain.height_at(gx.ravel(), gy.ravel()).reshape(gx.shape)
        out[q, 2] = float(np.std(z))
    return out


def collect(env: str, condition: str, seed: int, samples: int, out_dir: Path) -> Path:
    from arte.core.types import Pose
    from arte.pipeline.arte import Arte, configure_threads
    from arte.pipeline.config import ArteConfig
    from arte.runners.tour import ROAM_GOAL_RADIUS_M, PurePursuit, roam_path, robot_geometry
    from arte.sim import make_world
    from arte.supervision.patches import MapHistory, MapSnapshot

    world = make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    cfg = replace(ArteConfig(), method="mean", robot=robot_geometry(world))
    configure_threads(cfg)
    arte = Arte(cfg)
    sup = cfg.supervision
    hist = MapHistory(sup.snapshot_spacing_m, sup.snapshots_kept)
    names: list[str] = []
    path = roam_path(world)
    rec: dict[str, list] = {k: [] for k in ("win", "patch", "cost", "tc", "xy", "yaw", "speed", "truth")}
    pose_t, pose_xy, imu_t, imu_a, imu_w = [], [], [], [], []
    n_hist = 0
    for lap in range(4):
        follower = PurePursuit(path, 0.8)
        pose = world.pose
        while True:
            cmd = follower.command(pose)
            if cmd is None:
                break
            o = world.step(cmd)
            pose = o.true_pose
            before = arte.samples_seen
            arte.process(pose=o.odom_poses, imu=o.imu, scan=o.scan,
                         extrinsic=world.lidar_extrinsic, learn=False)  # fmt: skip
            for p in o.odom_poses:
                pose_t.append(p.stamp_s)
                pose_xy.append(tuple(p.position[:2]))
            if o.imu is not None and len(o.imu):
                imu_t.append(o.imu.stamps_s.copy())
                imu_a.append(o.imu.linear_acceleration.copy())
                imu_w.append(o.imu.angular_velocity.copy())
            h = len(arte.generator.history)
            snaps = arte.generator.history._snaps
            if snaps and (h != n_hist or (snaps and snaps[-1].stamp_s != getattr(hist, "_last_t", None))):
                last = snaps[-1]
                if getattr(hist, "_last_t", None) != last.stamp_s and arte.map is not None:
                    names, stack = channels(arte.map.layers(), arte.map._z_ref)
                    hist._snaps.append(MapSnapshot(stack, last.known, last.spec, last.robot_xy, last.stamp_s))
                    hist._last_t = last.stamp_s
                n_hist = h
            new = arte.recent_samples(arte.samples_seen - before) if arte.samples_seen > before else []
            o2w = world.odom_to_world()
            for s in new:
                t0 = s.stamp_s - (sup.window_m / 2) / max(s.speed_mps, 1e-3)
                snap = hist.lookup((s.x, s.y), sup.lookback_m, stamp_s=t0)
                if snap is None:
                    continue
                sp = Pose.from_xyz_rpy(s.x, s.y, 0.0, yaw_rad=s.yaw_rad, stamp_s=s.stamp_s)
                wheels = sup.robot.wheel_positions(sp)
                win, _ = cut(snap.cn, snap.spec, wheels)
                wxy = o2w.transform_points(np.c_[wheels, np.zeros(4)])[:, :2]
                rec["win"].append(win)
                rec["patch"].append(s.patch)
                rec["cost"].append(s.cost)
                rec["tc"].append(s.stamp_s)
                rec["xy"].append((s.x, s.y))
                rec["yaw"].append(s.yaw_rad)
                rec["speed"].append(s.speed_mps)
                rec["truth"].append(true_surface(world.terrain, wxy))
            if o.done or arte.samples_seen >= samples or o.time_s > 1500.0:
                break
        if arte.samples_seen >= samples or o.time_s > 1500.0:
            break
        path = list(reversed(path))
    out_dir.mkdir(parents=True, exist_ok=True)
    f = out_dir / f"{env}-{condition}-s{seed}.npz"
    np.savez_compressed(
        f,
        names=np.array(names),
        win=np.stack(rec["win"]).astype(np.float16),
        patch=np.stack(rec["patch"]),
        cost=np.array(rec["cost"]),
        tc=np.array(rec["tc"]),
        xy=np.array(rec["xy"]),
        yaw=np.array(rec["yaw"]),
        speed=np.array(rec["speed"]),
        truth=np.stack(rec["truth"]),
        pose_t=np.array(pose_t),
        pose_xy=np.array(pose_xy),
        imu_t=np.concatenate(imu_t),
        imu_a=np.concatenate(imu_a),
        imu_w=np.concatenate(imu_w),
    )
    print(f, len(rec["cost"]), "samples", flush=True)
    return f


def load(d: Path, env: str, cond: str, seed: int) -> dict[str, np.ndarray]:
    with np.load(d / f"{env}-{cond}-s{seed}.npz") as z:
        out = {k: z[k] for k in z.files}
    out["names"] = [str(n) for n in out["names"]]
    out["win"] = out["win"].astype(np.float32)
    return out


def relabel(z: dict[str, np.ndarray], window_m: float) -> np.ndarray:
    """C_r of each sample recomputed over `window_m` of travel centred on its centre."""
    from arte.core.types import ImuBatch
    from arte.supervision.cost import felt_cost

    t = z["pose_t"]
    order = np.argsort(t)
    t = t[order]
    xy = z["pose_xy"][order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, xy = t[keep], xy[keep]
    d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    it = z["imu_t"]
    out = np.full(len(z["tc"]), np.nan)
    for n, tc in enumerate(z["tc"]):
        dc = np.interp(tc, t, d)
        t0 = np.interp(dc - window_m / 2, d, t)
        t1 = np.interp(dc + window_m / 2, d, t)
        sel = (it >= t0) & (it <= t1)
        if sel.sum() >= 5:
            out[n] = felt_cost(ImuBatch(it[sel], z["imu_a"][sel], z["imu_w"][sel]))
    return out


NORM = {"height": 0.4, "cell_slope": math.radians(35), "cell_rough": 0.05}


def mosaic(
    z: dict[str, np.ndarray], chans: list[str], foot: int, norms: dict[str, float], pool: int = 1
) -> np.ndarray:
    """(B, C, 2f, 2f) mosaics of the chosen channels, each / its normaliser, clipped to [0, 1],
    unknown 0 (what the model would get), over a footprint of f cells per wheel."""
    idx = [z["names"].index(c) for c in chans]
    lo = WIN // 2 - foot // 2
    w = z["win"][:, :, idx, lo : lo + foot, lo : lo + foot]  # (B, 4, C, f, f)
    w = np.nan_to_num(w, nan=0.0)
    if pool > 1:
        b_, q_, c_, f_, _ = w.shape
        w = w.reshape(b_, q_, c_, f_ // pool, pool, f_ // pool, pool).mean(axis=(4, 6))
    for i, c in enumerate(chans):
        w[:, :, i] = np.clip(w[:, :, i] / norms[c], 0.0, 1.0)
    b, _, c, f, _ = w.shape
    top = np.concatenate([w[:, 0], w[:, 1]], axis=3)
    bot = np.concatenate([w[:, 2], w[:, 3]], axis=3)
    return np.concatenate([top, bot], axis=2).astype(np.float32)


def features(m: np.ndarray) -> np.ndarray:
    """patch_features for any channel count: per wheel and channel mean / max / std, per
    channel over the mosaic, and the raw cells."""
    b, c, n, _ = m.shape
    h = n // 2
    q = m.reshape(b, c, 2, h, 2, h).transpose(0, 1, 2, 4, 3, 5).reshape(b, c, 4, h * h)
    pw = np.stack([q.mean(-1), q.max(-1), q.std(-1)], -1).reshape(b, -1)
    wh = m.reshape(b, c, -1)
    pc = np.stack([wh.mean(-1), wh.max(-1), wh.std(-1)], -1).reshape(b, -1)
    return np.concatenate([pw, pc, m.reshape(b, -1)], 1)


def gbr(xtr, ytr, xte, yte) -> float:
    from sklearn.ensemble import HistGradientBoostingRegressor

    from arte.metrics.stats import spearman

    mdl = HistGradientBoostingRegressor(max_iter=300, learning_rate=0.05, max_leaf_nodes=15,
                                        min_samples_leaf=10, l2_regularization=1.0,
                                        early_stopping=False, random_state=0)  # fmt: skip
    ok = np.isfinite(ytr)
    mdl.fit(xtr[ok], ytr[ok])
    okt = np.isfinite(yte)
    return spearman(mdl.predict(xte[okt]), yte[okt])


def off_model(mtr, ytr, mte, yte) -> float:
    """The Off model (WheelPatchNet, train_offline's default fit) on 3-channel mosaics."""
    import torch

    from arte.metrics.stats import spearman
    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import make_model, train_offline
    from arte.supervision.generator import Sample

    cfg = ArteConfig()
    off = train_offline([Sample(p, float(c), 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
                         for p, c in zip(mtr, ytr, strict=True)], cfg)  # fmt: skip
    model = make_model(cfg)
    model.load_state_dict(off.model_state)
    model.eval()
    with torch.no_grad():
        probs = torch.softmax(model(torch.from_numpy(mte)), 1).numpy()
    return spearman(off.bins.expected_cost(probs), yte)


def score(d: Path, train: list[int], test: int, envs: list[str], off: bool = False,
          only: str = "", label25: bool = True) -> None:
    from arte.metrics.stats import spearman

    conds = ("offline", "online")
    data = {(e, c, s): load(d, e, c, s) for e in envs for c in conds for s in [*train, test]}
    z0 = next(iter(data.values()))
    names = z0["names"]
    # robust normalisers from the training seeds (offline, all envs): the 99th percentile
    for n in names:
        if n not in NORM:
            v = np.concatenate([data[(e, "offline", s)]["win"][:, :, names.index(n)].ravel()
                                for e in envs for s in train])  # fmt: skip
            NORM[n] = float(np.nanpercentile(v, 99)) or 1.0
    print("normalisers:", {k: round(v, 4) for k, v in NORM.items()})
    for z in data.values():
        z["cost25"] = relabel(z, 0.25)
        z["cost50"] = relabel(z, 0.5)
    print("\n## the label recomputed (0.5 m) against the generator's: Spearman")
    for k, z in data.items():
        print(k, round(spearman(z["cost50"], z["cost"]), 3), "0.25 m vs 0.5 m:",
              round(spearman(z["cost25"], z["cost"]), 3))  # fmt: skip
    print("\n## map feature vs the true surface under the wheels (Spearman, wheel means)")
    print("| env | cond | cell_rough~true0.25 | pf2_rough~true0.25 | pf3_rough~true0.25 | pf5_rough~true0.55 | pf5_rough~truestd0.5 |")
    for (e, c, s), z in data.items():
        if s != test:
            continue
        tr = z["truth"]  # (B, 4, 3)
        def wm(n, f=5):
            lo = WIN // 2 - f // 2
            return np.nanmean(z["win"][:, :, names.index(n), lo:lo + f, lo:lo + f], axis=(2, 3)).ravel()
        t25, t55, tsd = tr[:, :, 0].ravel(), tr[:, :, 1].ravel(), tr[:, :, 2].ravel()
        def sp(a, b):
            ok = np.isfinite(a) & np.isfinite(b)
            return spearman(a[ok], b[ok])
        print(f"| {e} | {c} | {sp(wm('cell_rough'), t25):.2f} | {sp(wm('pf2_rough'), t25):.2f} | "
              f"{sp(wm('pf3_rough'), t25):.2f} | {sp(wm('pf5_rough', 10), t55):.2f} | {sp(wm('pf5_rough', 10), tsd):.2f} |")
    sets = {
        "today (generator patch)": None,
        "h+cell (re-cut)": (["height", "cell_slope", "cell_rough"], 5),
        "h+pf1": (["height", "pf1_slope", "pf1_rough"], 5),
        "h+pf2": (["height", "pf2_slope", "pf2_rough"], 5),
        "h+pf3": (["height", "pf3_slope", "pf3_rough"], 5),
        "h+pf5": (["height", "pf5_slope", "pf5_rough"], 5),
        "h+pf2s+pf3r": (["height", "pf2_slope", "pf3_rough"], 5),
        "h+pf2s+pf5r": (["height", "pf2_slope", "pf5_rough"], 5),
        "h+pf3s+pf5r": (["height", "pf3_slope", "pf5_rough"], 5),
        "h+pf2 foot10": (["height", "pf2_slope", "pf2_rough"], 10),
        "h+pf3 foot10": (["height", "pf3_slope", "pf3_rough"], 10),
        "h+pf2s+pf5r foot10": (["height", "pf2_slope", "pf5_rough"], 10),
        "h+pf2 foot10 pool2": (["height", "pf2_slope", "pf2_rough"], 10, 2),
        "h+pf3 foot10 pool2": (["height", "pf3_slope", "pf3_rough"], 10, 2),
        "h+cell foot10 pool2": (["height", "cell_slope", "cell_rough"], 10, 2),
        "h+pf2+pf5r (4ch)": (["height", "pf2_slope", "pf2_rough", "pf5_rough"], 5),
        "h+pf2+pf3r+pf5r (5ch)": (["height", "pf2_slope", "pf2_rough", "pf3_rough", "pf5_rough"], 5),
        "h+pf2+count": (["height", "pf2_slope", "pf2_rough", "count"], 5),
        "h+pf2+veg": (["height", "pf2_slope", "pf2_rough", "veg"], 5),
    }
    if only:
        sets = {k: v for k, v in sets.items() if k in only.split(";")}
    if off:
        print(f"\n## Off model vs reference, offline condition, train {train}, test {test}")
        for name, spec in sets.items():
            if spec is None or len(spec[0]) != 3:
                continue
            cells = []
            for e in envs:
                tr = [data[(e, "offline", s)] for s in train]
                te = data[(e, "offline", test)]
                mtr = np.concatenate([mosaic(z, spec[0], spec[1], NORM, *spec[2:]) for z in tr])
                mte = mosaic(te, spec[0], spec[1], NORM, *spec[2:])
                ytr = np.concatenate([z["cost"] for z in tr])
                ref = gbr(features(mtr), ytr, features(mte), te["cost"])
                om = off_model(mtr, ytr, mte, te["cost"]) if mtr.shape[-1] == 10 else math.nan
                cells.append(f"{om:.2f} / {ref:.2f}")
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    print(f"\n## reference Spearman, train seeds {train}, test seed {test}; label 0.5 m / 0.25 m")
    print("| features | " + " | ".join(f"{e} {c}" for e in envs for c in conds) + " | mean |")
    for name, spec in sets.items():
        row50, row25 = [], []
        for e in envs:
            for c in conds:
                tr = [data[(e, c, s)] for s in train]
                te = data[(e, c, test)]
                if spec is None:
                    from arte.experiments.reference import patch_features as pf
                    f = lambda z: pf(z["patch"])  # noqa: E731
                else:
                    f = lambda z: features(mosaic(z, spec[0], spec[1], NORM, *spec[2:]))  # noqa: E731
                xtr = np.concatenate([f(z) for z in tr])
                xte = f(te)
                row50.append(gbr(xtr, np.concatenate([z["cost"] for z in tr]), xte, te["cost"]))
                row25.append(
                    gbr(xtr, np.concatenate([z["cost25"] for z in tr]), xte, te["cost25"])
                    if label25 else math.nan
                )
        cells = " | ".join(f"{a:.2f} / {b:.2f}" for a, b in zip(row50, row25))
        print(f"| {name} | {cells} | {np.mean(row50):.3f} / {np.mean(row25):.3f} |", flush=True)


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("--env", required=True)
    c.add_argument("--condition", required=True)
    c.add_argument("--seed", type=int, required=True)
    c.add_argument("--samples", type=int, default=500)
    c.add_argument("--out", type=Path, default=Path("runs/cn"))
    sc = sub.add_parser("score")
    sc.add_argument("--dir", type=Path, default=Path("runs/cn"))
    sc.add_argument("--train", default="0,1")
    sc.add_argument("--test", type=int, default=2)
    sc.add_argument("--envs", default="env1,env2,env3")
    sc.add_argument("--off", action="store_true")
    sc.add_argument("--only", default="")
    sc.add_argument("--no-label25", action="store_true")
    a = ap.parse_args(argv)
    if a.cmd == "collect":
        collect(a.env, a.condition, a.seed, a.samples, a.out)
    else:
        score(a.dir, [int(x) for x in a.train.split(",")], a.test, a.envs.split(","), a.off,
              a.only, not a.no_label25)


if __name__ == "__main__":
    main(sys.argv[1:])
