"""The one thread policy of ARTE's numerical libraries: torch's intra-op threads and numba's.

torch's count is process-wide; numba's is per calling thread (a thread that never sets it uses
every core, and numba's parallel reductions then round differently). Both are set by an
explicit call, never as a side effect of building a component: a program that embeds ARTE
keeps its own settings unless it asks. The loop's counts live on its configs (`ArteConfig`'s
`torch_threads`, `map_threads`, `costmap_threads`; `MPPIConfig.threads`); why 1 is the default
for each is said there.
"""

from __future__ import annotations

import contextlib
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


__all__ = ["set_threads", "torch_threads"]
