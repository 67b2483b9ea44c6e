"""The one thread policy of ARTE's numerical libraries: torch's intra-op threads and numba's.

torch's count is process-wide; numba's is per calling thread (a thread that never sets it uses
every core, and numba's parallel reductions then round differently). Both are set by an
explicit call, never as a side effect of building a component: a program that embeds ARTE
keeps its own settings unless it asks. The loop's counts live on its configs (`ArteConfig`'s
`torch_threads`, `map_threads`, `costmap_threads`; `MPPIConfig.threads`); why 1 is the default
for each is said there.

The cores a loop may use (`ArteConfig.cores`, default its share of the machine) are the CPUs
this process may run on divided by the loops the machine runs at once: a study that runs N
loops in N worker processes declares them (`sharing_cores(N)`, inherited by the workers through
the environment), a robot's loop has the machine. A loop with two cores or more runs its
independent work on a helper thread beside the main one (the learning step beside the costmap,
the ray walk and the plane fit beside the other map kernels), each kernel on one thread as
before: the same bits, only the timing changes.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from arte.core.limits import check_threads


def set_threads(torch_threads: int | None = None, numba_threads: int | None = None) -> None:
    """Set torch's intra-op threads (process-wide) and numba's threads (for the calling thread,
    at most the `NUMBA_NUM_THREADS` numba was started with); None leaves that library as it
    is. ConfigError for a count outside [1, 256]."""
    if torch_threads is not None:
        check_threads("set_threads", "torch_threads", torch_threads)
        import torch

        if torch.get_num_threads() != torch_threads:
            torch.set_num_threads(torch_threads)
    if numba_threads is not None:
        check_threads("set_threads", "numba_threads", numba_threads)
        import numba

        numba.set_num_threads(min(numba_threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """torch's intra-op threads set to `n` inside the block and put back after it, even when
    the block raises (for one large pass, such as the costmap's, inside a small-batch loop);
    None changes nothing."""
    if n is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    set_threads(torch_threads=n)
    try:
        yield
    finally:
        set_threads(torch_threads=before)


LOOPS_ENV = "ARTE_LOOPS_PER_MACHINE"
"""The environment variable that holds the loops the machine runs at once (`sharing_cores`)."""


def machine_cores() -> int:
    """The CPUs this process may run on (its affinity where the OS tells it, else all)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def loops_per_machine() -> int:
    """The loops the machine runs at once, as the environment declares (1 if unset or not a
    positive integer)."""
    try:
        return max(1, int(os.environ.get(LOOPS_ENV, "1")))
    except ValueError:
        return 1


def loop_cores() -> int:
    """One loop's share of the machine: `machine_cores() // loops_per_machine()`, at least 1."""
    return max(1, machine_cores() // loops_per_machine())


@contextlib.contextmanager
def sharing_cores(loops: int) -> Iterator[None]:
    """Inside the block the machine runs `loops` loops at once (a study's worker processes,
    which inherit the environment when they start): each loop's `loop_cores()` is its share.
    Nested blocks multiply; the environment is put back after the block."""
    check_threads("sharing_cores", "loops", loops)
    before = os.environ.get(LOOPS_ENV)
    os.environ[LOOPS_ENV] = str(loops * loops_per_machine())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(LOOPS_ENV, None)
        else:
            os.environ[LOOPS_ENV] = before


__all__ = [
    "LOOPS_ENV",
    "loop_cores",
    "loops_per_machine",
    "machine_cores",
    "set_threads",
    "sharing_cores",
    "torch_threads",
]
