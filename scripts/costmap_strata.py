"""Where a Table II method's planner costmap misranks the probe's places: per probe stratum
(the road's centre, the gaps beside it, the north and south bands), the mean true level and the
mean price of the planner's map, pooled over the trials, and the mean Spearman within a stratum
(issue 30: the costmap-Spearman target).

Usage: `python scripts/costmap_strata.py results/table2 [methods] [suffix]`, e.g.
`python scripts/costmap_strata.py results/table2 eru,oracle -prior-tour`.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from arte.metrics.stats import spearman


def main(folder: str, methods: str = "eru,oracle", suffix: str = "-prior-tour") -> None:
    for env in ("env1", "env2", "env3"):
        for method in methods.split(","):
            strata: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
            for path in sorted(Path(folder, "runs").glob(f"{env}-{method}-t*{suffix}.json")):
                rec = json.loads(path.read_text())
                rec = rec.get("result", rec)
                cm = rec["costmap"]
                level = np.asarray(cm["truth_level"], dtype=float)
                price = np.asarray(cm["planner"]["pred"], dtype=float)
                for s, a, b in zip(cm["strata"], level, price, strict=True):
                    if np.isfinite(a) and np.isfinite(b):  # lethal and unknown places left out
                        strata[s][0].append(a)
                        strata[s][1].append(b)
            if not strata:
                continue
            cells = [
                f"{s} {np.mean(t):.2f}/{np.mean(p):.2f} (n {len(t)})"
                for s, (t, p) in sorted(strata.items())
            ]
            within = [
                spearman(np.asarray(p), np.asarray(t))
                for t, p in strata.values()
                if len(t) > 10 and np.ptp(t) > 0 and np.ptp(p) > 0
            ]
            rho = f"{np.mean(within):.2f}" if within else "–"
            print(f"{env} {method}: truth/price " + ", ".join(cells) + f"; within a stratum {rho}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
