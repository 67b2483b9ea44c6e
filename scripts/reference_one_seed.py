"""The check's reference trained as a loop learns: on one seed's 500 online samples, tested on
the next seed's (cyclically), per env: what the loop's learners' held-out online Spearman in
Table II can be set against (issue 30; the check's own Spearman trains on every other seed).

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
        sets = {s: load_set(cache_path(cache, env, "online", s, 500), env, "online", s)
                for s in seeds}  # fmt: skip
        rho = []
        for i, train in enumerate(seeds):
            test = sets[seeds[(i + 1) % len(seeds)]]
            fit = fit_reference(sets[train].patches, sets[train].costs, test.patches, test.costs)
            rho.append(fit.spearman)
        print(f"{env}: {np.mean(rho):.2f} [{min(rho):.2f}, {max(rho):.2f}]")


if __name__ == "__main__":
    main(*sys.argv[1:3])
