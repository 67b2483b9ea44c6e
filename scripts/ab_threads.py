"""How the loop uses the two cores (issue 32), in one process: `arte bench cycle --no-sweep`'s
measurement (`arte.bench.cycle.run`) for each `Threads` setting, the settings alternated by
round (the VM's speed moves by more between runs than these differences).
Usage: `python scripts/ab_threads.py [rounds] [cycles]`; prints p50 (p95) of the cycle and of
its stages, milliseconds."""

from __future__ import annotations

import sys

from arte.bench.cycle import Threads, run

SETTINGS = (
    ("serial (default)", Threads()),
    ("parallel learning", Threads(parallel_learning=True)),
    ("parallel learning, costmap 2 threads", Threads(costmap_threads=2, parallel_learning=True)),
)


def main(rounds: int = 2, cycles: int = 60) -> None:
    for r in range(rounds):
        for name, th in SETTINGS if r % 2 == 0 else SETTINGS[::-1]:
            out = run(cycles, sweep=False, threads=th)
            stages = " ".join(
                f"{k} {out[f'{k}_p50_ms']:.1f} ({out[f'{k}_p95_ms']:.1f})"
                for k in ("map_insert", "map_layers", "learning", "costmap")
                if f"{k}_p50_ms" in out
            )
            print(
                f"round {r + 1} {name}: cycle {out['cycle_p50_ms']:.1f} ({out['cycle_p95_ms']:.1f})"
                f" | {stages} | dense loop {out['full_cycle_p50_ms']:.1f}"
                f" ({out['full_cycle_p95_ms']:.1f})",
                flush=True,
            )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
