"""Quick: the Off model on h + plane-fit channels with linear, log and standardised scalings."""
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import cn_study as cs

d = Path("runs/cn")
train = [int(x) for x in sys.argv[1].split(",")]
test = int(sys.argv[2])
chans = sys.argv[3].split(",") if len(sys.argv) > 3 else ["height", "pf2_slope", "pf2_rough"]


def raw(z):
    idx = [z["names"].index(c) for c in chans]
    w = z["win"][:, :, idx, 3:8, 3:8]
    b = w.shape[0]
    top = np.concatenate([w[:, 0], w[:, 1]], axis=3)
    bot = np.concatenate([w[:, 2], w[:, 3]], axis=3)
    return np.concatenate([top, bot], axis=2).astype(np.float32)  # NaN = unknown


def lin(m):
    out = np.nan_to_num(m.copy(), nan=0.0)
    for i, c in enumerate(chans):
        norm = {"height": 0.4}.get(c, math.radians(35) if "slope" in c else 0.05)
        out[:, i] = np.clip(out[:, i] / norm, 0, 1)
    return out


def logr(m):
    out = lin(m)
    for i, c in enumerate(chans):
        if "rough" in c:
            v = np.nan_to_num(m[:, i], nan=0.0)
            out[:, i] = np.where(v > 0, np.clip(np.log(np.maximum(v, 1e-9) / 1e-3) / math.log(300.0), 0, 1), 0)
    return out


for env in ("env1", "env2", "env3"):
    tr = [cs.load(d, env, "offline", s) for s in train]
    te = cs.load(d, env, "offline", test)
    ytr = np.concatenate([z["cost"] for z in tr])
    row = []
    for name, f in (("linear", lin), ("log rough", logr)):
        mtr = np.concatenate([f(raw(z)) for z in tr])
        mte = f(raw(te))
        row.append(f"{name} {cs.off_model(mtr, ytr, mte, te['cost']):.2f}")
        if name == "log rough":
            mu = mtr.mean(axis=(0, 2, 3), keepdims=True)
            sd = mtr.std(axis=(0, 2, 3), keepdims=True) + 1e-6
            row.append(f"log+std {cs.off_model((mtr - mu) / sd, ytr, (mte - mu) / sd, te['cost']):.2f}")
            row.append(f"ref {cs.gbr(cs.features(mtr), ytr, cs.features(mte), te['cost']):.2f}")
    print(env, " | ".join(row), flush=True)
