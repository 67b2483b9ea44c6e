"""What the map shows of each terrain class: C_r and the C_n patch means per (ground, vegetation)
class under the robot, from the cached sample sets (the class is the simulator's truth at the
sample's place, for this analysis only).

    python scripts/class_cn.py env1 0,1,2
"""

from __future__ import annotations

import sys

import numpy as np

from arte.runners.samples import collect_sets
from arte.runners.truth import class_name, terrain_classes
from arte.sim import make_world


def main(env: str, seeds: list[int]) -> None:
    for cond in ("offline", "online"):
        sets = collect_sets([env], [cond], seeds, 500, "runs/cache")
        rows: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
        for seed in seeds:
            s = sets[(env, cond, seed)]
            world = make_world(env, cond, seed)
            xy = world.odom_origin.transform_points(np.column_stack([s.xy, np.zeros(len(s.xy))]))
            r, c = world.terrain.nearest_index(xy[:, 0], xy[:, 1])
            cls = terrain_classes(world.terrain)[r, c]
            for k in np.unique(cls):
                m = cls == k
                costs, means = rows.setdefault(class_name(world.terrain, int(k)), ([], []))
                costs.append(s.costs[m])
                means.append(s.patches[m].mean(axis=(2, 3)))
        print(f"{env} {cond} (seeds {seeds})")
        print("| class | samples | C_r median | C_n mean height / slope / roughness |")
        print("|---|---|---|---|")
        for name, (costs, means) in sorted(rows.items()):
            cs, ps = np.concatenate(costs), np.concatenate(means)
            if cs.size >= 15:
                h, sl, ro = ps.mean(axis=0)
                print(
                    f"| {name} | {cs.size} | {np.median(cs):.2f} | {h:.3f} / {sl:.3f} / {ro:.3f} |"
                )


if __name__ == "__main__":
    main(
        sys.argv[1] if len(sys.argv) > 1 else "env1",
        [int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "0,1,2").split(",")],
    )
