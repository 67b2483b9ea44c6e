"""Scratch lab (issue 30, env1): does a costmap that knows sparser ground decide the route earlier?

    python scripts/horizon_lab.py OUT.jsonl env1 eru,off 0,1,2,3,4 0.5 0.25

One Table II run (`run_table2`, held-out scoring off) per method x seed x least known share of
the costmap (`CostmapConfig.min_known_fraction`), in this process, each appended to OUT.jsonl
as it finishes (a run already there is skipped). Only the costmap's share changes: the far
views the learner is trained on keep the default's (their sample sets are the cached ones).
Settings are chosen on seeds 0-4 only (the project's rule); nothing here sets a default.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import sys
from pathlib import Path

import arte.experiments.table2.run as run_mod
from arte.experiments.table2.spec import Table2Spec
from arte.pipeline import Arte


def main() -> None:
    out, env, methods, seeds, *shares = sys.argv[1:]
    path = Path(out)
    done = set()
    if path.exists():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            done.add((r["method"], r["trial"], r["share"]))
    for seed in (int(s) for s in seeds.split(",")):
        for share in (float(s) for s in shares):

            def patched(cfg, off, _share=share):  # type: ignore[no-untyped-def]
                c = copy.copy(cfg)
                object.__setattr__(
                    c, "costmap", dataclasses.replace(cfg.costmap, min_known_fraction=_share)
                )
                return Arte(c, off)

            run_mod.Arte = patched  # type: ignore[assignment,misc]
            for method in methods.split(","):
                if (method, seed, share) in done:
                    continue
                spec = Table2Spec(env=env, method=method, trial=seed, heldout=False)
                rec = run_mod.run_table2(spec)
                row = {
                    "method": method, "trial": seed, "share": share,
                    "route": rec["route"], "success": rec["success"],
                    "time_s": rec["time_s"], "pmi": rec["pmi"],
                    "top5": rec["pmi_interval"], "band_costs": rec["band_costs"],
                    "planner_spearman": rec["costmap"]["planner"],
                }  # fmt: skip
                with path.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                print(method, seed, share, rec["route"], rec["pmi"], flush=True)


if __name__ == "__main__":
    main()
