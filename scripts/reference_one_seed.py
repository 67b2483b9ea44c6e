"""The check's reference trained as a loop learns: on one seed's 500 online samples, tested on
the next seed's (cyclically), per env: what the loop's learners' held-out online Spearman in
Table II can be set against (issue 30; the check's own Spearman trains on every other seed);
and the same with that seed's 500 offline samples mixed in, as a replay memory that kept the
offline condition would (same looks, the old labels).

Usage: `python scripts/reference_one_seed.py [cache] [seeds]`, e.g.
`python scripts/reference_one_seed.py runs/cache 10,11,12,13,14`."""

from __future__ import annotations

import sys

import numpy as np

from arte.experiments.reference import fit_reference
from arte.runners.samples import cache_path, load_set


def main(cache: str = "runs/cache", seeds_arg: str = "10,11,12,13,14") -> None:
    seeds = [int(s) for s in seeds_arg.split(",")]
    for env in ("env1", "env2", "env3"):
        on, off = (
            {s: load_set(cache_path(cache, env, c, s, 500), env, c, s) for s in seeds}
            for c in ("online", "offline")
        )
        rho, mixed = [], []
        for i, train in enumerate(seeds):
            test = on[seeds[(i + 1) % len(seeds)]]
            fit = fit_reference(on[train].patches, on[train].costs, test.patches, test.costs)
            rho.append(fit.spearman)
            x = np.concatenate([off[train].patches, on[train].patches])
            y = np.concatenate([off[train].costs, on[train].costs])
            mixed.append(fit_reference(x, y, test.patches, test.costs).spearman)
        print(f"{env}: online {np.mean(rho):.2f} [{min(rho):.2f}, {max(rho):.2f}]; "
              f"with the offline samples mixed in {np.mean(mixed):.2f}")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:3])
