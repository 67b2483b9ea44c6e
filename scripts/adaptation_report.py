"""Rewrite an adaptation folder's report over every run it holds (issue 29): after several
`arte experiment adaptation` commands into one folder (the defaults, then another ERU setting),
each command's report covers only its own runs; this one covers them all.

    python scripts/adaptation_report.py results/adaptation "<command 1>" "<command 2>"
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from arte.experiments.adaptation import RESULT_VERSION, write_report


def main(folder: str, commands: list[str]) -> None:
    root = Path(folder)
    results = {}
    for path in sorted((root / "runs").glob("*.json")):
        rec = json.loads(path.read_text())
        if rec.get("version") != RESULT_VERSION:
            print(f"skipped {path.name}: result version {rec.get('version')}", file=sys.stderr)
            continue
        results[rec["key"]] = rec
    if not results:
        raise SystemExit(f"no runs under {root / 'runs'}")
    md = write_report(results, root, " ; ".join(commands))
    print(f"{len(results)} runs; report: {md}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2:])
