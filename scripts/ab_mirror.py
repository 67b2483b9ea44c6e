"""What the learners' `mirror` costs a step (issue 30): two ERU learners of the loop's
configuration, `OCLConfig.mirror` off and on, each with a full memory of 500 random patches,
stepped alternately (the order swapping every round) on the same batches of 10: one `observe`
in three, else `rehearse` (as the loop's replay), 1 torch thread; p50 and p95 after 50 rounds.

    python scripts/ab_mirror.py [rounds]
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
import torch

from arte.learning import make_learner
from arte.pipeline.config import ArteConfig
from arte.pipeline.offline import make_model


def main(rounds: int = 600) -> None:
    torch.set_num_threads(1)
    cfg = ArteConfig()
    g = torch.Generator().manual_seed(0)
    xs = torch.rand(500, 3, 10, 10, generator=g)
    ys = torch.randint(0, cfg.num_classes, (500,), generator=g)
    learners = {}
    for mirror in (False, True):
        torch.manual_seed(0)
        ocl = dataclasses.replace(cfg.ocl, mirror=mirror)
        learner = make_learner("eru", make_model(cfg), (3, 10, 10), cfg.num_classes, ocl, 0)
        learner.memory.update(xs, ys)
        learners[mirror] = learner
    times: dict[bool, list[float]] = {False: [], True: []}
    for i in range(rounds):
        k = (i * 10) % 490
        x, y = xs[k : k + 10], ys[k : k + 10]
        for mirror in (False, True) if i % 2 else (True, False):
            t0 = time.perf_counter()
            if i % 3:
                learners[mirror].rehearse(x, y)
            else:
                learners[mirror].observe(x, y)
            times[mirror].append((time.perf_counter() - t0) * 1e3)
    for mirror in (False, True):
        a = np.array(times[mirror][50:])
        print(f"mirror {mirror}: step p50 {np.median(a):.3f} ms, p95 {np.percentile(a, 95):.3f} ms")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
