"""The sweep engine the studies run on (floor 1: it needs only `core`): a spec per run, a run
function, a result store of one JSON record per run, resume, run locks, Ray when asked.

- `arte.sweep.store`: `ResultStore`, the records' envelope, lookups and run locks;
- `arte.sweep.engine`: `run_sweep`, the `Study` protocol, `run_study` and the `Standing` a
  report reads;
- `arte.sweep.records`: the strict JSON codec of every record and report.

Nothing here knows a study: a study (`arte.experiments`) gives its specs, its run function and
its report.
"""

from arte.sweep.engine import Standing, Study, command_lines, run_study, run_sweep
from arte.sweep.store import (
    IncompleteRecord,
    Lookup,
    NewerRecordError,
    Result,
    ResultStore,
    RunLock,
    Spec,
    SweepError,
    check_key,
)

__all__ = [
    "IncompleteRecord",
    "Lookup",
    "NewerRecordError",
    "Result",
    "ResultStore",
    "RunLock",
    "Spec",
    "Standing",
    "Study",
    "SweepError",
    "check_key",
    "command_lines",
    "run_study",
    "run_sweep",
]
