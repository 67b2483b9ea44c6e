"""Table III's study run as its command runs it: `arte.sweep.run_study` of an `OclStudy`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from arte.experiments.ocl import OclStudy, RunSpec
from arte.sweep import run_study


def run_table3(
    specs: Sequence[RunSpec], out: Path, workers: int = 1, command: str = "", **kw: Any
) -> dict[str, Any]:
    """The study of `specs` into `out` (its report's command line `command`)."""
    return run_study(OclStudy(Path(out), tuple(specs), command), specs, workers, **kw)
