"""What `ArteConfig.reprice_steps` costs in costmap quality (issue 32): two loops on the bench's
inputs (`arte bench cycle`'s drive, ERU, a learning step in every cycle with a new sample), one
re-pricing after every step (`reprice_steps=1`), one at the default; per cycle, how far the
default's costmap lies from the every-step one (cost, on the [0, 1] class scale, over the known
cells). Usage: `python scripts/reprice_lag.py [cycles]`."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from arte.bench import cycle as bench
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.mapping.synthetic import DemoTerrain, LidarModel
from arte.pipeline import Arte, ArteConfig, train_offline
from arte.supervision.generator import Sample


def main(cycles: int = 120) -> None:
    terrain = DemoTerrain(0, size_m=40.0)
    scans = bench._scans(terrain, 20, LidarModel())
    base = ArteConfig(method="eru", min_online_batch=1)
    rng = np.random.default_rng(0)
    warm = [
        Sample(rng.uniform(0, 1, (3, 10, 10)).astype(np.float32), float(c), 0, 0, 0, 0, 1, 1)
        for c in rng.uniform(0, 2, 200)
    ]
    off = train_offline(warm, replace(base, offline=replace(base.offline, epochs=2)))
    loops = [Arte(replace(base, reprice_steps=1), off), Arte(base, off)]
    for a in loops:
        for i in range(0, 200, 10):
            a.add_samples(warm[i : i + 10])
            a.process()
    imu_rng = np.random.default_rng(1)
    inv = loops[0].robot.lidar_extrinsic.inverse()
    mean_d, max_d, t = [], [], 0.0
    for k in range(cycles):
        pose_s, local = scans[k % len(scans)]
        shift = (k // len(scans)) * len(scans) * bench.SPEED_MPS / bench.SCAN_HZ
        n = int(bench.IMU_HZ / bench.SCAN_HZ)
        acc = np.zeros((n, 3), np.float32)
        acc[:, 2] = 9.81 + imu_rng.normal(0, 0.3, n)
        imu = ImuBatch(t + (np.arange(n) + 1) / bench.IMU_HZ, acc,
                       imu_rng.normal(0, 0.02, (n, 3)).astype(np.float32))  # fmt: skip
        t += 1.0 / bench.SCAN_HZ
        lp = Pose((pose_s.position[0] + shift, *pose_s.position[1:]), pose_s.orientation, t)
        b = lp.compose(inv)
        m = int(bench.POSE_HZ / bench.SCAN_HZ)
        poses = [Pose((b.position[0] + bench.SPEED_MPS * (j + 1 - m) / bench.POSE_HZ,
                       *b.position[1:]), b.orientation, t + (j + 1 - m) / bench.POSE_HZ)
                 for j in range(m)]  # fmt: skip
        for a in loops:
            a.process(pose=poses, imu=imu, scan=PointCloud(local, "lidar", t))
        c0, c1 = loops[0].costmap, loops[1].costmap
        assert c0 is not None and c1 is not None
        known = ~c0.unknown & ~c0.lethal
        if not known.any():
            continue
        d = np.abs(c0.cost - c1.cost)[known]
        mean_d.append(float(d.mean()))
        max_d.append(float(d.max()))
    print(f"reprice_steps {base.reprice_steps} against 1, {cycles} cycles, "
          f"steps {loops[1].step_count}, re-pricings {loops[1].reprices} / {loops[0].reprices}")  # fmt: skip
    print(f"costmap |difference| over known cells: mean {np.mean(mean_d):.4f} "
          f"(p95 of cycles {np.percentile(mean_d, 95):.4f}), largest {max(max_d):.4f}")  # fmt: skip
    spread = loops[0].costmap
    assert spread is not None
    print(f"for scale: the costmap's own spread (std over known cells) {spread.cost[~spread.unknown & ~spread.lethal].std():.4f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 120)
