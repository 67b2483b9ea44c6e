"""How the loop uses the two cores (issue 32), cycle by cycle in one process: one `Arte` per
setting (serial; the learning step on its own thread; that and the costmap pass on two torch
threads), fed the inputs of `arte bench cycle`'s drive (ERU, a learning step in every cycle with
a new sample) in the same cycles, the order of the loops rotating every cycle, so the VM's
speed, which moves by more between runs than these settings differ, moves them alike. The loops
learn the same steps and publish the same costmaps (checked every cycle).
Usage: `python scripts/ab_threads.py [cycles]`; prints p50 (p95) of the cycle and its stages, ms."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from arte.bench import cycle as bench
from arte.core.types import ImuBatch, PointCloud, Pose
from arte.mapping.synthetic import DemoTerrain, LidarModel
from arte.pipeline import Arte, ArteConfig, configure_threads, train_offline
from arte.supervision.generator import Sample

SETTINGS = {
    "one core (cores=1)": {"cores": 1},
    "two cores (cores=2)": {"cores": 2},
    "two cores, the costmap's products on 2 threads": {"cores": 2, "costmap_threads": 2},
}


def main(cycles: int = 150) -> None:
    terrain = DemoTerrain(0, size_m=40.0)
    scans = bench._scans(terrain, 20, LidarModel())
    base = ArteConfig(method="eru", min_online_batch=1)
    configure_threads(base)
    rng = np.random.default_rng(0)
    warm = [
        Sample(rng.uniform(0, 1, (3, 10, 10)).astype(np.float32), float(c), 0, 0, 0, 0, 1, 1)
        for c in rng.uniform(0, 2, 200)
    ]
    off = train_offline(warm, replace(base, offline=replace(base.offline, epochs=2)))
    loops = {name: Arte(replace(base, **over), off) for name, over in SETTINGS.items()}
    for a in loops.values():
        for i in range(0, 200, 10):
            a.add_samples(warm[i : i + 10])
            a.process()
    imu_rng = np.random.default_rng(1)
    inv = next(iter(loops.values())).robot.lidar_extrinsic.inverse()
    names = list(loops)
    t = 0.0
    for k in range(cycles + 5):
        if k == 5:  # untimed first cycles: numba's cached kernels load on first use
            for a in loops.values():
                for v in a.timings.values():
                    v.clear()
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
        order = names[k % len(names) :] + names[: k % len(names)]
        for name in order:
            loops[name].process(pose=poses, imu=imu, scan=PointCloud(local, "lidar", t))
        c = [loops[name].costmap for name in names]
        assert all(x is not None for x in c)
        for x in c[1:]:
            assert x is not None and c[0] is not None
            np.testing.assert_allclose(x.cost, c[0].cost, rtol=1e-5, atol=1e-5)
    print(f"{cycles} cycles, each setting's loop in turn every cycle; ms, p50 (p95)")
    for name, a in loops.items():
        tm = a.timings
        stages = " ".join(
            f"{s} {tm[s].quantile(50):.1f} ({tm[s].quantile(95):.1f})"
            for s in ("map_insert", "map_layers", "learning", "costmap")
            if tm[s].count
        )
        print(f"{name}: cycle {tm['cycle'].quantile(50):.1f} ({tm['cycle'].quantile(95):.1f})"
              f" | {stages} | steps {a.step_count}")  # fmt: skip
        a.close()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 150)
